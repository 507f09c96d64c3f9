<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-13T23:39:02.402653+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="highway-fast.nod.xml"/>
        <edge-files value="highway-fast.edg.xml"/>
    </input>

    <output>
        <output-file value="highway-fast.net.xml"/>
    </output>

    <processing>
        <offset.disable-normalization value="true"/>
    </processing>

    <junctions>
        <no-turnarounds value="true"/>
    </junctions>

    <report>
        <verbose value="false"/>
    </report>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="0.00,0.00,2300.00,0.00" origBoundary="0.00,0.00,2300.00,0.00" projParameter="!"/>

    <edge id=":n_in_0" function="internal">
        <lane id=":n_in_0_0" index="0" speed="33.33" length="0.10" shape="400.00,-8.00 400.00,-8.00"/>
        <lane id=":n_in_0_1" index="1" speed="33.33" length="0.10" shape="400.00,-4.80 400.00,-4.80"/>
        <lane id=":n_in_0_2" index="2" speed="33.33" length="0.10" shape="400.00,-1.60 400.00,-1.60"/>
    </edge>
    <edge id=":n_main_0" function="internal">
        <lane id=":n_main_0_0" index="0" speed="33.33" length="0.10" shape="2100.00,-8.00 2100.00,-8.00"/>
        <lane id=":n_main_0_1" index="1" speed="33.33" length="0.10" shape="2100.00,-4.80 2100.00,-4.80"/>
        <lane id=":n_main_0_2" index="2" speed="33.33" length="0.10" shape="2100.00,-1.60 2100.00,-1.60"/>
    </edge>

    <edge id="e_in" from="n_start" to="n_in" priority="10">
        <lane id="e_in_0" index="0" speed="33.33" length="400.00" shape="0.00,-8.00 400.00,-8.00"/>
        <lane id="e_in_1" index="1" speed="33.33" length="400.00" shape="0.00,-4.80 400.00,-4.80"/>
        <lane id="e_in_2" index="2" speed="33.33" length="400.00" shape="0.00,-1.60 400.00,-1.60"/>
    </edge>
    <edge id="e_main" from="n_in" to="n_main" priority="10">
        <lane id="e_main_0" index="0" speed="33.33" length="1700.00" shape="400.00,-8.00 2100.00,-8.00"/>
        <lane id="e_main_1" index="1" speed="33.33" length="1700.00" shape="400.00,-4.80 2100.00,-4.80"/>
        <lane id="e_main_2" index="2" speed="33.33" length="1700.00" shape="400.00,-1.60 2100.00,-1.60"/>
    </edge>
    <edge id="e_out" from="n_main" to="n_end" priority="10">
        <lane id="e_out_0" index="0" speed="33.33" length="200.00" shape="2100.00,-8.00 2300.00,-8.00"/>
        <lane id="e_out_1" index="1" speed="33.33" length="200.00" shape="2100.00,-4.80 2300.00,-4.80"/>
        <lane id="e_out_2" index="2" speed="33.33" length="200.00" shape="2100.00,-1.60 2300.00,-1.60"/>
    </edge>

    <junction id="n_end" type="dead_end" x="2300.00" y="0.00" incLanes="e_out_0 e_out_1 e_out_2" intLanes="" shape="2300.00,-9.60 2300.00,0.00"/>
    <junction id="n_in" type="priority" x="400.00" y="0.00" incLanes="e_in_0 e_in_1 e_in_2" intLanes=":n_in_0_0 :n_in_0_1 :n_in_0_2" shape="400.00,0.00 400.00,-9.60 400.00,0.00">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="n_main" type="priority" x="2100.00" y="0.00" incLanes="e_main_0 e_main_1 e_main_2" intLanes=":n_main_0_0 :n_main_0_1 :n_main_0_2" shape="2100.00,0.00 2100.00,-9.60 2100.00,0.00">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="n_start" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes="" shape="0.00,0.00 0.00,-9.60"/>

    <connection from="e_in" to="e_main" fromLane="0" toLane="0" via=":n_in_0_0" dir="s" state="M"/>
    <connection from="e_in" to="e_main" fromLane="1" toLane="1" via=":n_in_0_1" dir="s" state="M"/>
    <connection from="e_in" to="e_main" fromLane="2" toLane="2" via=":n_in_0_2" dir="s" state="M"/>
    <connection from="e_main" to="e_out" fromLane="0" toLane="0" via=":n_main_0_0" dir="s" state="M"/>
    <connection from="e_main" to="e_out" fromLane="1" toLane="1" via=":n_main_0_1" dir="s" state="M"/>
    <connection from="e_main" to="e_out" fromLane="2" toLane="2" via=":n_main_0_2" dir="s" state="M"/>

    <connection from=":n_in_0" to="e_main" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":n_in_0" to="e_main" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":n_in_0" to="e_main" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":n_main_0" to="e_out" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":n_main_0" to="e_out" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":n_main_0" to="e_out" fromLane="2" toLane="2" dir="s" state="M"/>

</net>
