<?xml version="1.0" encoding="UTF-8"?>
<!-- highway-fast: e_in (insertion/warm-up zone) -> e_main (ego region) -> e_out (exit) ; 3 lanes, 120 km/h -->
<edges>
    <edge id="e_in"   from="n_start" to="n_in"   numLanes="3" speed="33.33" priority="10"/>
    <edge id="e_main" from="n_in"    to="n_main" numLanes="3" speed="33.33" priority="10"/>
    <edge id="e_out"  from="n_main"  to="n_end"  numLanes="3" speed="33.33" priority="10"/>
</edges>
