<?xml version="1.0" encoding="UTF-8"?>
<!-- Written for this repository (not part of the upstream source):
     moderate demand for highway.net.xml. Flow vehicles use SUMO's default vehicle type. -->
<routes>
    <route id="x_main" edges="145354574 189597495 E0 191842213"/>
    <route id="x_ramp" edges="153180751 201283198 201283198.145 201283198.145.16 E0 191842213"/>

    <flow id="x_main" route="x_main" begin="0" end="7200" vehsPerHour="1800" departLane="best" departSpeed="max"/>
    <flow id="x_ramp" route="x_ramp" begin="0" end="7200" vehsPerHour="300" departLane="best" departSpeed="max"/>
</routes>
