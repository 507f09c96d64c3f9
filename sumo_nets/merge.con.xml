<?xml version="1.0" encoding="UTF-8"?>
<!-- merge: explicit lane connections. The main road keeps its 2 lanes (m_in 0,1 -> m_acc 1,2 -> m_out 0,1),
     the ramp feeds the acceleration lane (ramp 0 -> m_acc 0) and m_acc lane 0 has NO successor:
     vehicles on it must change left into m_acc lane 1 before the end of m_acc. -->
<connections>
    <connection from="m_in"  to="m_acc" fromLane="0" toLane="1"/>
    <connection from="m_in"  to="m_acc" fromLane="1" toLane="2"/>
    <connection from="ramp"  to="m_acc" fromLane="0" toLane="0"/>
    <connection from="m_acc" to="m_out" fromLane="1" toLane="0"/>
    <connection from="m_acc" to="m_out" fromLane="2" toLane="1"/>
    <delete     from="m_acc" to="m_out" fromLane="0" toLane="0"/>
</connections>
