<?xml version="1.0" encoding="UTF-8"?>
<!-- Written for this repository (not part of the upstream source):
     flows on the four independent straight 2-lane roads of net.net.xml.
     Flow vehicles use SUMO's default vehicle type. -->
<routes>
    <route id="x_D" edges="D"/>
    <route id="x_C" edges="C"/>
    <route id="x_B" edges="B"/>
    <route id="x_A" edges="A"/>

    <flow id="x_D" route="x_D" begin="0" end="7200" vehsPerHour="1800" departLane="best" departSpeed="max"/>
    <flow id="x_C" route="x_C" begin="0" end="7200" vehsPerHour="1200" departLane="best" departSpeed="max"/>
    <flow id="x_B" route="x_B" begin="0" end="7200" vehsPerHour="600" departLane="best" departSpeed="max"/>
    <flow id="x_A" route="x_A" begin="0" end="7200" vehsPerHour="300" departLane="best" departSpeed="max"/>
</routes>
