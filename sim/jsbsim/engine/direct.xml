<?xml version="1.0"?>
<!-- Thruster that passes the engine's output straight through as thrust (no propeller model).
     With an <electric_engine> the thrust is power [W] x throttle x 3.2808 N (measured: 3048 W -> 10 kN). -->
<direct name="direct"/>
