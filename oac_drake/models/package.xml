<?xml version="1.0"?>
<!-- The models of oac-drake as a ROS/Drake package: with this folder registered in a
     PackageMap (oac_drake.station.models.add_oac_drake_package), files here are
     package://oac_drake/... URIs, e.g. package://oac_drake/arm/rx60_like.sdf,
     package://oac_drake/pg70/pg70.sdf, package://oac_drake/station/table.sdf. -->
<package format="2">
  <name>oac_drake</name>
  <version>0.1.0</version>
  <description>
    Models of oac-drake: a 6-DOF arm in the class of the Staubli RX60, a Schunk PG 70
    parallel-jaw gripper, the table with the arm's pedestal, and the built-in objects.
  </description>
  <maintainer email="oac-drake@users.noreply.github.com">oac-drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
