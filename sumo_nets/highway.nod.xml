<?xml version="1.0" encoding="UTF-8"?>
<!-- highway: straight 4-lane motorway, x axis = driving direction (east) -->
<nodes>
    <node id="n_start" x="0.0"    y="0.0" type="priority"/>
    <node id="n_in"    x="400.0"  y="0.0" type="priority"/>
    <node id="n_main"  x="2400.0" y="0.0" type="priority"/>
    <node id="n_end"   x="2600.0" y="0.0" type="priority"/>
</nodes>
