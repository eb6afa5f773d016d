"""The robot, pen and table models of cewrite-drake (installed as cewrite_drake.models)."""
