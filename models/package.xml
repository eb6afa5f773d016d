<?xml version="1.0"?>
<!-- Lets Drake's PackageMap resolve package://cewrite_drake/... to this folder. -->
<package format="2">
  <name>cewrite_drake</name>
  <version>0.1.0</version>
  <description>Robot, pen and table models of cewrite-drake, written for this project.</description>
  <maintainer email="cewrite@example.org">cewrite-drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
