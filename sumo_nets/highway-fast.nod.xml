<?xml version="1.0" encoding="UTF-8"?>
<!-- highway-fast: straight 3-lane motorway, x axis = driving direction (east) -->
<nodes>
    <node id="n_start" x="0.0"    y="0.0" type="priority"/>
    <node id="n_in"    x="400.0"  y="0.0" type="priority"/>
    <node id="n_main"  x="2100.0" y="0.0" type="priority"/>
    <node id="n_end"   x="2300.0" y="0.0" type="priority"/>
</nodes>
