<?xml version="1.0" encoding="UTF-8"?>
<!-- Written for this repository (not part of the upstream source).
     highway.net.xml has a ramp-metering traffic light "J2" on the on-ramp whose
     default program (programID 0) stays red for 10000 s (in the upstream SUMO game a
     player switches it). This additional program is loaded last and therefore active:
     it keeps the ramp meter green, so on-ramp vehicles can merge. -->
<additional>
    <tlLogic id="J2" type="static" programID="always_green" offset="0">
        <phase duration="3600" state="GG"/>
    </tlLogic>
</additional>
