<?xml version="1.0" encoding="UTF-8"?>
<!-- Written for this repository (not part of the upstream source):
     moderate demand for ramp.net.xml. Flow vehicles use SUMO's default vehicle type. -->
<routes>
    <route id="x_main" edges="gneE2 offramp gneE3 gneE7 gneE8 gneE11"/>
    <route id="x_onramp" edges="gneE15 gneE17 gneE18 gneE13 gneE14 gneE7 gneE8 gneE11"/>
    <route id="x_offramp" edges="gneE2 offramp gneE4 gneE16 gneE18 gneE9"/>

    <flow id="x_main" route="x_main" begin="0" end="7200" vehsPerHour="1800" departLane="best" departSpeed="max"/>
    <flow id="x_onramp" route="x_onramp" begin="0" end="7200" vehsPerHour="300" departLane="best" departSpeed="max"/>
    <flow id="x_offramp" route="x_offramp" begin="0" end="7200" vehsPerHour="200" departLane="best" departSpeed="max"/>
</routes>
