<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2022-07-05 19:56:16 by Eclipse SUMO netconvert Version v1_13_0+1391-e3705e540b5
<configuration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <sumo-net-file value="ramp.net.xml"/>
    </input>

    <processing>
        <geometry.min-radius.fix.railways value="false"/>
        <geometry.max-grade.fix value="false"/>
        <offset.disable-normalization value="true"/>
        <lefthand value="false"/>
    </processing>

    <junctions>
        <no-turnarounds value="true"/>
        <junctions.corner-detail value="0"/>
        <junctions.limit-turn-speed value="-1"/>
        <rectangular-lane-cut value="false"/>
    </junctions>

    <pedestrian>
        <walkingareas value="false"/>
    </pedestrian>

</configuration>
-->

<net version="1.9" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="-577.08,-122.81,1409.70,62.04" origBoundary="-10000000000.00,-10000000000.00,10000000000.00,10000000000.00" projParameter="!"/>

    <edge id=":gneJ13_0" function="internal">
        <lane id=":gneJ13_0_0" index="0" speed="23.61" length="0.29" shape="58.33,34.02 58.55,34.23"/>
    </edge>
    <edge id=":gneJ14_0" function="internal">
        <lane id=":gneJ14_0_0" index="0" speed="13.89" length="8.87" shape="-46.01,16.63 -43.89,18.23 -42.41,19.42 -40.79,20.17 -38.27,20.42"/>
    </edge>
    <edge id=":gneJ14_1" function="internal">
        <lane id=":gneJ14_1_0" index="0" speed="13.89" length="8.88" shape="-47.15,20.38 -38.27,20.42"/>
    </edge>
    <edge id=":gneJ15_0" function="internal">
        <lane id=":gneJ15_0_0" index="0" speed="33.33" length="0.10" width="3.20" shape="-195.67,51.59 -195.67,51.59"/>
        <lane id=":gneJ15_0_1" index="1" speed="33.33" length="0.10" width="3.20" shape="-195.67,54.79 -195.67,54.79"/>
        <lane id=":gneJ15_0_2" index="2" speed="33.33" length="0.10" shape="-195.67,57.99 -195.67,57.99"/>
    </edge>
    <edge id=":gneJ16_0" function="internal">
        <lane id=":gneJ16_0_0" index="0" speed="13.89" length="0.10" width="3.20" shape="-66.77,2.96 -66.77,2.96"/>
    </edge>
    <edge id=":gneJ3_0" function="internal">
        <lane id=":gneJ3_0_0" index="0" speed="23.61" length="3.79" shape="-142.69,51.59 -141.57,51.57 -140.80,51.46 -140.08,51.18 -139.10,50.65"/>
    </edge>
    <edge id=":gneJ3_1" function="internal">
        <lane id=":gneJ3_1_0" index="0" speed="33.33" length="3.83" shape="-142.69,54.79 -138.85,54.79"/>
        <lane id=":gneJ3_1_1" index="1" speed="33.33" length="3.83" shape="-142.69,57.99 -138.85,57.99"/>
    </edge>
    <edge id=":gneJ4_0" function="internal">
        <lane id=":gneJ4_0_0" index="0" speed="23.61" length="4.28" shape="75.58,50.12 76.52,50.95 77.28,51.40 78.15,51.59 79.40,51.63"/>
    </edge>
    <edge id=":gneJ4_1" function="internal">
        <lane id=":gneJ4_1_0" index="0" speed="33.33" length="4.42" shape="74.98,54.83 79.40,54.83"/>
        <lane id=":gneJ4_1_1" index="1" speed="33.33" length="4.42" shape="74.98,58.03 79.40,58.03"/>
    </edge>
    <edge id=":gneJ5_0" function="internal">
        <lane id=":gneJ5_0_0" index="0" speed="13.89" length="0.84" shape="-85.22,20.33 -85.01,20.21 -84.85,20.15 -84.68,20.12 -84.43,20.12"/>
    </edge>
    <edge id=":gneJ6_0" function="internal">
        <lane id=":gneJ6_0_0" index="0" speed="23.61" length="5.70" shape="41.60,20.13 43.25,19.98 44.33,19.59 45.36,18.96 46.84,18.14"/>
    </edge>
    <edge id=":gneJ6_1" function="internal">
        <lane id=":gneJ6_1_0" index="0" speed="23.61" length="5.34" shape="41.60,20.13 43.14,20.23 44.15,20.61 45.04,21.32 46.17,22.43"/>
    </edge>
    <edge id=":gneJ7_0" function="internal">
        <lane id=":gneJ7_0_0" index="0" speed="33.33" length="8.00" shape="190.13,54.83 198.13,54.83"/>
        <lane id=":gneJ7_0_1" index="1" speed="33.33" length="8.00" shape="190.13,58.03 198.13,58.03"/>
    </edge>
    <edge id=":gneJ8_0" function="internal">
        <lane id=":gneJ8_0_0" index="0" speed="33.33" length="0.30" shape="300.18,54.83 300.49,54.83"/>
        <lane id=":gneJ8_0_1" index="1" speed="33.33" length="0.30" shape="300.18,58.03 300.48,58.03"/>
    </edge>

    <edge id="gneE11" from="gneJ8" to="gneJ11" priority="1">
        <lane id="gneE11_0" index="0" speed="33.33" length="1109.23" shape="300.49,54.83 1409.71,57.24"/>
        <lane id="gneE11_1" index="1" speed="33.33" length="1109.23" shape="300.48,58.03 1409.70,60.44"/>
    </edge>
    <edge id="gneE13" from="gneJ6" to="gneJ13" priority="1">
        <lane id="gneE13_0" index="0" speed="33.33" length="16.80" shape="46.17,22.43 58.33,34.02"/>
    </edge>
    <edge id="gneE14" from="gneJ13" to="gneJ4" priority="1">
        <lane id="gneE14_0" index="0" speed="13.89" length="23.30" shape="58.55,34.23 75.58,50.12"/>
    </edge>
    <edge id="gneE15" from="gneJ12" to="gneJ16" priority="1">
        <lane id="gneE15_0" index="0" speed="13.89" length="231.11" width="3.20" shape="-259.79,-124.15 -66.77,2.96"/>
    </edge>
    <edge id="gneE16" from="gneJ5" to="gneJ14" priority="1">
        <lane id="gneE16_0" index="0" speed="13.89" length="37.28" shape="-84.43,20.12 -47.15,20.38"/>
    </edge>
    <edge id="gneE17" from="gneJ16" to="gneJ14" priority="2">
        <lane id="gneE17_0" index="0" speed="13.89" length="24.85" width="3.20" shape="-66.77,2.96 -46.01,16.63"/>
    </edge>
    <edge id="gneE18" from="gneJ14" to="gneJ6" priority="1">
        <lane id="gneE18_0" index="0" speed="13.89" length="79.88" shape="-38.27,20.42 41.60,20.13"/>
    </edge>
    <edge id="gneE2" from="gneJ2" to="gneJ15" priority="1">
        <lane id="gneE2_0" index="0" speed="33.33" length="381.41" width="3.20" shape="-577.08,51.59 -195.67,51.59"/>
        <lane id="gneE2_1" index="1" speed="33.33" length="381.41" width="3.20" shape="-577.08,54.79 -195.67,54.79"/>
        <lane id="gneE2_2" index="2" speed="33.33" length="381.41" width="3.20" shape="-577.08,57.99 -195.67,57.99"/>
    </edge>
    <edge id="gneE3" from="gneJ3" to="gneJ4" priority="1">
        <lane id="gneE3_0" index="0" speed="33.33" length="213.84" shape="-138.85,54.79 74.98,54.83"/>
        <lane id="gneE3_1" index="1" speed="33.33" length="213.84" shape="-138.85,57.99 74.98,58.03"/>
    </edge>
    <edge id="gneE4" from="gneJ3" to="gneJ5" priority="1">
        <lane id="gneE4_0" index="0" speed="13.89" length="61.82" shape="-139.10,50.65 -85.22,20.33"/>
    </edge>
    <edge id="gneE7" from="gneJ4" to="gneJ7" priority="1">
        <lane id="gneE7_0" index="0" speed="33.33" length="110.73" acceleration="1" shape="79.40,51.63 190.13,51.63"/>
        <lane id="gneE7_1" index="1" speed="33.33" length="110.73" shape="79.40,54.83 190.13,54.83"/>
        <lane id="gneE7_2" index="2" speed="33.33" length="110.73" shape="79.40,58.03 190.13,58.03"/>
    </edge>
    <edge id="gneE8" from="gneJ7" to="gneJ8" priority="1">
        <lane id="gneE8_0" index="0" speed="33.33" length="102.05" shape="198.13,54.83 300.18,54.83"/>
        <lane id="gneE8_1" index="1" speed="33.33" length="102.05" shape="198.13,58.03 300.18,58.03"/>
    </edge>
    <edge id="gneE9" from="gneJ6" to="gneJ9" priority="1">
        <lane id="gneE9_0" index="0" speed="33.33" length="197.45" shape="46.84,18.14 224.67,-67.66"/>
    </edge>
    <edge id="offramp" from="gneJ15" to="gneJ3" priority="1">
        <lane id="offramp_0" index="0" speed="33.33" length="52.98" width="3.20" shape="-195.67,51.59 -142.69,51.59"/>
        <lane id="offramp_1" index="1" speed="33.33" length="52.98" width="3.20" shape="-195.67,54.79 -142.69,54.79"/>
        <lane id="offramp_2" index="2" speed="33.33" length="52.98" shape="-195.67,57.99 -142.69,57.99"/>
    </edge>

    <tlLogic id="gneJ16" type="static" programID="0" offset="0">
        <phase duration="3"  state="y"/>
        <phase duration="10000" state="G"/>
        <phase duration="3"  state="y"/>
        <phase duration="10000" state="r"/>
    </tlLogic>

    <junction id="gneJ11" type="dead_end" x="1409.70" y="62.04" incLanes="gneE11_0 gneE11_1" intLanes="" shape="1409.71,55.64 1409.70,62.04"/>
    <junction id="gneJ12" type="dead_end" x="-260.67" y="-122.81" incLanes="" intLanes="" shape="-260.67,-122.81 -258.91,-125.48"/>
    <junction id="gneJ13" type="priority" x="57.34" y="35.29" incLanes="gneE13_0" intLanes=":gneJ13_0_0" shape="57.45,35.40 59.64,33.06 59.44,32.87 57.23,35.18">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>
    <junction id="gneJ14" type="priority" x="-40.73" y="22.03" incLanes="gneE17_0 gneE16_0" intLanes=":gneJ14_0_0 :gneJ14_1_0" shape="-38.26,22.02 -38.28,18.82 -45.13,15.30 -46.89,17.97 -47.14,18.78 -47.16,21.98">
        <request index="0" response="00" foes="10" cont="0"/>
        <request index="1" response="01" foes="01" cont="0"/>
    </junction>
    <junction id="gneJ15" type="priority" x="-195.67" y="59.59" incLanes="gneE2_0 gneE2_1 gneE2_2" intLanes=":gneJ15_0_0 :gneJ15_0_1 :gneJ15_0_2" shape="-195.67,59.59 -195.67,49.99 -195.67,59.59">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="gneJ16" type="traffic_light" x="-67.65" y="4.30" incLanes="gneE15_0" intLanes=":gneJ16_0_0" shape="-67.65,4.30 -65.89,1.63 -67.65,4.30">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>
    <junction id="gneJ2" type="dead_end" x="-577.08" y="59.59" incLanes="" intLanes="" shape="-577.08,59.59 -577.08,49.99"/>
    <junction id="gneJ3" type="priority" x="-151.72" y="59.59" incLanes="offramp_0 offramp_1 offramp_2" intLanes=":gneJ3_0_0 :gneJ3_1_0 :gneJ3_1_1" shape="-138.85,59.59 -138.85,53.19 -138.31,52.04 -139.88,49.25 -142.69,49.99 -142.69,59.59">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="gneJ4" type="priority" x="83.42" y="59.63" incLanes="gneE14_0 gneE3_0 gneE3_1" intLanes=":gneJ4_0_0 :gneJ4_1_0 :gneJ4_1_1" shape="79.40,59.63 79.40,50.03 76.67,48.95 74.49,51.29 74.98,53.23 74.98,59.63">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="gneJ5" type="priority" x="-84.44" y="21.72" incLanes="gneE4_0" intLanes=":gneJ5_0_0" shape="-84.44,21.72 -84.42,18.52 -86.01,18.93">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>
    <junction id="gneJ6" type="priority" x="43.11" y="21.72" incLanes="gneE18_0" intLanes=":gneJ6_0_0 :gneJ6_1_0" shape="45.07,23.59 47.27,21.27 47.54,19.58 46.15,16.70 41.60,18.53 41.61,21.73">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="gneJ7" type="priority" x="194.13" y="59.63" incLanes="gneE7_0 gneE7_1 gneE7_2" intLanes=":gneJ7_0_0 :gneJ7_0_1" shape="198.13,59.63 198.13,53.23 190.13,50.03 190.13,59.63">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="gneJ8" type="priority" x="300.33" y="59.63" incLanes="gneE8_0 gneE8_1" intLanes=":gneJ8_0_0 :gneJ8_0_1" shape="300.48,59.63 300.49,53.23 300.18,53.23 300.18,59.63">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="gneJ9" type="dead_end" x="225.37" y="-66.22" incLanes="gneE9_0" intLanes="" shape="223.98,-69.10 225.37,-66.22"/>

    <connection from="gneE13" to="gneE14" fromLane="0" toLane="0" via=":gneJ13_0_0" dir="s" state="M"/>
    <connection from="gneE14" to="gneE7" fromLane="0" toLane="0" pass="1" via=":gneJ4_0_0" dir="s" state="M"/>
    <connection from="gneE15" to="gneE17" fromLane="0" toLane="0" via=":gneJ16_0_0" tl="gneJ16" linkIndex="0" dir="s" state="O"/>
    <connection from="gneE16" to="gneE18" fromLane="0" toLane="0" via=":gneJ14_1_0" dir="s" state="m"/>
    <connection from="gneE17" to="gneE18" fromLane="0" toLane="0" via=":gneJ14_0_0" dir="s" state="M"/>
    <connection from="gneE18" to="gneE9" fromLane="0" toLane="0" via=":gneJ6_0_0" dir="s" state="M"/>
    <connection from="gneE18" to="gneE13" fromLane="0" toLane="0" via=":gneJ6_1_0" dir="L" state="M"/>
    <connection from="gneE2" to="offramp" fromLane="0" toLane="0" via=":gneJ15_0_0" dir="s" state="M"/>
    <connection from="gneE2" to="offramp" fromLane="1" toLane="1" via=":gneJ15_0_1" dir="s" state="M"/>
    <connection from="gneE2" to="offramp" fromLane="2" toLane="2" via=":gneJ15_0_2" dir="s" state="M"/>
    <connection from="gneE3" to="gneE7" fromLane="0" toLane="1" pass="1" via=":gneJ4_1_0" dir="s" state="M"/>
    <connection from="gneE3" to="gneE7" fromLane="1" toLane="2" pass="1" via=":gneJ4_1_1" dir="s" state="M"/>
    <connection from="gneE4" to="gneE16" fromLane="0" toLane="0" via=":gneJ5_0_0" dir="s" state="M"/>
    <connection from="gneE7" to="gneE8" fromLane="1" toLane="0" via=":gneJ7_0_0" dir="s" state="M"/>
    <connection from="gneE7" to="gneE8" fromLane="2" toLane="1" via=":gneJ7_0_1" dir="s" state="M"/>
    <connection from="gneE8" to="gneE11" fromLane="0" toLane="0" via=":gneJ8_0_0" dir="s" state="M"/>
    <connection from="gneE8" to="gneE11" fromLane="1" toLane="1" via=":gneJ8_0_1" dir="s" state="M"/>
    <connection from="offramp" to="gneE4" fromLane="0" toLane="0" pass="1" via=":gneJ3_0_0" dir="R" state="M"/>
    <connection from="offramp" to="gneE3" fromLane="1" toLane="0" pass="1" via=":gneJ3_1_0" dir="s" state="M"/>
    <connection from="offramp" to="gneE3" fromLane="2" toLane="1" pass="1" via=":gneJ3_1_1" dir="s" state="M"/>

    <connection from=":gneJ13_0" to="gneE14" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":gneJ14_0" to="gneE18" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":gneJ14_1" to="gneE18" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":gneJ15_0" to="offramp" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":gneJ15_0" to="offramp" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":gneJ15_0" to="offramp" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":gneJ16_0" to="gneE17" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":gneJ3_0" to="gneE4" fromLane="0" toLane="0" dir="R" state="M"/>
    <connection from=":gneJ3_1" to="gneE3" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":gneJ3_1" to="gneE3" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":gneJ4_0" to="gneE7" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":gneJ4_1" to="gneE7" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from=":gneJ4_1" to="gneE7" fromLane="1" toLane="2" dir="s" state="M"/>
    <connection from=":gneJ5_0" to="gneE16" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":gneJ6_0" to="gneE9" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":gneJ6_1" to="gneE13" fromLane="0" toLane="0" dir="L" state="M"/>
    <connection from=":gneJ7_0" to="gneE8" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":gneJ7_0" to="gneE8" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":gneJ8_0" to="gneE11" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":gneJ8_0" to="gneE11" fromLane="1" toLane="1" dir="s" state="M"/>

</net>
