<?xml version="1.0"?>
<package format="2">
  <name>fml_drake_models</name>
  <version>0.1.0</version>
  <description>UR3 arm, table and boxes for the fml_drake record-plan-check-execute loop.</description>
  <maintainer email="fml_drake@example.invalid">fml_drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
