<?xml version="1.0" encoding="UTF-8"?>
<!-- highway-fast: background traffic fed at the upstream end of e_in for the whole simulation -->
<routes>
    <route id="r_traffic" edges="e_in e_main e_out"/>
    <flow id="f_traffic" type="traffic" route="r_traffic" begin="0" end="100000" vehsPerHour="2400"
          departLane="best" departPos="base" departSpeed="max"/>
</routes>
