<?xml version="1.0" encoding="UTF-8"?>
<!-- merge: background traffic on the motorway (from the start of m_in) and on the on-ramp -->
<routes>
    <route id="r_main" edges="m_in m_acc m_out"/>
    <route id="r_ramp" edges="ramp m_acc m_out"/>
    <flow id="f_main" type="traffic" route="r_main" begin="0" end="100000" vehsPerHour="1800"
          departLane="best" departPos="base" departSpeed="max"/>
    <flow id="f_ramp" type="traffic" route="r_ramp" begin="0" end="100000" vehsPerHour="400"
          departLane="best" departPos="base" departSpeed="max"/>
</routes>
