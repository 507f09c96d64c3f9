<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-13T23:39:02.689711+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="merge.nod.xml"/>
        <edge-files value="merge.edg.xml"/>
        <connection-files value="merge.con.xml"/>
    </input>

    <output>
        <output-file value="merge.net.xml"/>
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

    <location netOffset="0.00,0.00" convBoundary="0.00,-70.00,1511.00,0.00" origBoundary="0.00,-70.00,1511.00,0.00" projParameter="!"/>

    <edge id=":n_acc_end_0" function="internal">
        <lane id=":n_acc_end_0_0" index="0" speed="33.33" length="8.00" shape="1003.00,-4.80 1011.00,-4.80"/>
        <lane id=":n_acc_end_0_1" index="1" speed="33.33" length="8.00" shape="1003.00,-1.60 1011.00,-1.60"/>
    </edge>
    <edge id=":n_merge_0" function="internal">
        <lane id=":n_merge_0_0" index="0" speed="33.33" length="3.00" shape="800.00,-4.80 803.00,-4.80"/>
        <lane id=":n_merge_0_1" index="1" speed="33.33" length="3.00" shape="800.00,-1.60 803.00,-1.60"/>
    </edge>
    <edge id=":n_merge_2" function="internal">
        <lane id=":n_merge_2_0" index="0" speed="30.55" length="3.00" shape="800.00,-8.00 803.00,-8.00"/>
    </edge>

    <edge id="m_acc" from="n_merge" to="n_acc_end" priority="10">
        <lane id="m_acc_0" index="0" speed="33.33" length="200.00" acceleration="1" shape="803.00,-8.00 1003.00,-8.00"/>
        <lane id="m_acc_1" index="1" speed="33.33" length="200.00" shape="803.00,-4.80 1003.00,-4.80"/>
        <lane id="m_acc_2" index="2" speed="33.33" length="200.00" shape="803.00,-1.60 1003.00,-1.60"/>
    </edge>
    <edge id="m_in" from="n_start" to="n_merge" priority="10">
        <lane id="m_in_0" index="0" speed="33.33" length="800.00" shape="0.00,-4.80 800.00,-4.80"/>
        <lane id="m_in_1" index="1" speed="33.33" length="800.00" shape="0.00,-1.60 800.00,-1.60"/>
    </edge>
    <edge id="m_out" from="n_acc_end" to="n_end" priority="10">
        <lane id="m_out_0" index="0" speed="33.33" length="500.00" shape="1011.00,-4.80 1511.00,-4.80"/>
        <lane id="m_out_1" index="1" speed="33.33" length="500.00" shape="1011.00,-1.60 1511.00,-1.60"/>
    </edge>
    <edge id="ramp" from="n_ramp_start" to="n_merge" priority="5" shape="451.50,-70.00 601.50,-30.00 701.50,-10.00 741.50,-6.40 801.50,-6.40">
        <lane id="ramp_0" index="0" speed="27.78" length="355.47" shape="451.91,-71.55 601.86,-31.56 701.73,-11.59 741.57,-8.00 800.00,-8.00"/>
    </edge>

    <junction id="n_acc_end" type="priority" x="1007.00" y="0.00" incLanes="m_acc_0 m_acc_1 m_acc_2" intLanes=":n_acc_end_0_0 :n_acc_end_0_1" shape="1011.00,0.00 1011.00,-6.40 1007.97,-7.23 1006.03,-8.77 1004.79,-9.36 1003.00,-9.60 1003.00,0.00">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="n_end" type="dead_end" x="1511.00" y="0.00" incLanes="m_out_0 m_out_1" intLanes="" shape="1511.00,-6.40 1511.00,0.00"/>
    <junction id="n_merge" type="priority" x="801.50" y="0.00" incLanes="m_in_0 m_in_1 ramp_0" intLanes=":n_merge_0_0 :n_merge_0_1 :n_merge_2_0" shape="803.00,0.00 803.00,-9.60 800.00,-9.60 800.00,0.00">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="n_ramp_start" type="dead_end" x="451.50" y="-70.00" incLanes="" intLanes="" shape="451.50,-70.00 452.32,-73.09"/>
    <junction id="n_start" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes="" shape="0.00,0.00 0.00,-6.40"/>

    <connection from="m_acc" to="m_out" fromLane="1" toLane="0" via=":n_acc_end_0_0" dir="s" state="M"/>
    <connection from="m_acc" to="m_out" fromLane="2" toLane="1" via=":n_acc_end_0_1" dir="s" state="M"/>
    <connection from="m_in" to="m_acc" fromLane="0" toLane="1" via=":n_merge_0_0" dir="s" state="M"/>
    <connection from="m_in" to="m_acc" fromLane="1" toLane="2" via=":n_merge_0_1" dir="s" state="M"/>
    <connection from="ramp" to="m_acc" fromLane="0" toLane="0" via=":n_merge_2_0" dir="s" state="M"/>

    <connection from=":n_acc_end_0" to="m_out" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":n_acc_end_0" to="m_out" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":n_merge_0" to="m_acc" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from=":n_merge_0" to="m_acc" fromLane="1" toLane="2" dir="s" state="M"/>
    <connection from=":n_merge_2" to="m_acc" fromLane="0" toLane="0" dir="s" state="M"/>

</net>
