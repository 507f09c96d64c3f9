<?xml version="1.0" encoding="UTF-8"?>
<!-- Vehicle types shared by highway.sumocfg, highway-fast.sumocfg and merge.sumocfg.
     traffic : background traffic, 85 % passenger cars / 15 % trucks (sampled per vehicle)
     ego     : the RL-controlled vehicle; NOT used by any flow, the harness adds it via TraCI vehicle.add
     Only attributes known to both SUMO 1.15 and 1.28 are used. -->
<additional>
    <vTypeDistribution id="traffic">
        <!-- cars: desired speed = speedFactor * 33.33 m/s = 25 m/s on average (sd 2.7 m/s, 20..31.7 m/s) -->
        <vType id="car" vClass="passenger" probability="0.85"
               length="4.5" width="1.8" minGap="2.5" maxSpeed="44.44"
               accel="2.6" decel="4.5" emergencyDecel="9.0" sigma="0.5" tau="1.0"
               speedFactor="normc(0.75,0.08,0.60,0.95)"
               carFollowModel="Krauss" laneChangeModel="LC2013"
               lcStrategic="1.0" lcCooperative="1.0" lcSpeedGain="1.0" lcKeepRight="1.0" lcAssertive="1.0"
               color="1,1,0"/>
        <!-- trucks: maxSpeed 25 m/s (90 km/h), desired ~23 m/s, sluggish, keep right, rarely overtake -->
        <vType id="truck" vClass="truck" probability="0.15" guiShape="truck"
               length="12.0" width="2.5" minGap="3.0" maxSpeed="25.0"
               accel="1.2" decel="4.0" emergencyDecel="7.0" sigma="0.4" tau="1.2"
               speedFactor="normc(0.70,0.04,0.60,0.80)"
               carFollowModel="Krauss" laneChangeModel="LC2013"
               lcStrategic="1.0" lcCooperative="1.0" lcSpeedGain="0.3" lcKeepRight="5.0" lcAssertive="1.0"
               color="0.55,0.55,0.6"/>
    </vTypeDistribution>

    <!-- ego: deterministic (sigma 0, speedFactor exactly 1 -> may drive up to the 33.33 m/s limit) -->
    <vType id="ego" vClass="passenger" length="5.0" width="1.8" minGap="2.5" maxSpeed="40.0"
           accel="5.0" decel="6.0" emergencyDecel="9.0" sigma="0" tau="1.0"
           speedFactor="1.0" speedDev="0"
           carFollowModel="Krauss" laneChangeModel="LC2013"
           color="1,0,0"/>
</additional>
