"""The shipped writing scenarios (installed as cewrite_drake.scenarios): ``cewrite scenarios`` lists them."""
