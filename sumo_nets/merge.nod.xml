<?xml version="1.0" encoding="UTF-8"?>
<!-- merge: 2-lane motorway (east-bound along y=0) with a 1-lane on-ramp from the right joining
     through a 200 m acceleration lane (m_acc lane 0) that ends at n_acc_end -->
<nodes>
    <node id="n_start"     x="0.0"    y="0.0"   type="priority"/>
    <node id="n_merge"     x="801.5"  y="0.0"   type="priority"/>
    <node id="n_acc_end"   x="1007.0" y="0.0"   type="priority"/>
    <node id="n_end"       x="1511.0" y="0.0"   type="priority"/>
    <node id="n_ramp_start" x="451.5" y="-70.0" type="priority"/>
</nodes>
