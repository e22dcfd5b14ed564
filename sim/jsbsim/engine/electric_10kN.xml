<?xml version="1.0"?>
<!-- "Engine" of the tow aircraft: a direct-thrust source, thrust = 10 kN x throttle (Table 1, eq. 16).
     JSBSim's electric engine with the direct thruster yields thrust [N] = power [W] x 3.2808 x throttle,
     so 3048 W gives 10 000 N at full throttle (tests/test_sim_aircraft.py checks it). -->
<electric_engine name="electric_10kN">
  <power unit="WATTS"> 3048.0 </power>
</electric_engine>
