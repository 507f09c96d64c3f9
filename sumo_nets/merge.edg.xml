<?xml version="1.0" encoding="UTF-8"?>
<!-- merge: m_in (2 lanes) -> m_acc (3 lanes; lane 0 = acceleration lane fed by the ramp) -> m_out (2 lanes)
     ramp (1 lane, 100 km/h) -> m_acc lane 0 ; lane connections are fixed in merge.con.xml -->
<edges>
    <edge id="m_in"  from="n_start"   to="n_merge"   numLanes="2" speed="33.33" priority="10"/>
    <edge id="m_acc" from="n_merge"   to="n_acc_end" numLanes="3" speed="33.33" priority="10"/>
    <edge id="m_out" from="n_acc_end" to="n_end"     numLanes="2" speed="33.33" priority="10"/>
    <!-- the ramp's right-spread lane must end where m_acc lane 0 begins (centre y = -8.0), so the
         geometry ends 1.6 m left of that centre line and runs parallel to the motorway for the last 60 m -->
    <edge id="ramp"  from="n_ramp_start" to="n_merge" numLanes="1" speed="27.78" priority="5"
          shape="451.50,-70.00 601.50,-30.00 701.50,-10.00 741.50,-6.40 801.50,-6.40"/>
</edges>
