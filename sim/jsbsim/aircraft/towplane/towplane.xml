<?xml version="1.0"?>
<!--
  towplane: the tow aircraft of Sgarioto, Williams & Trivailo (2006), Table 1, as a 6-DoF JSBSim model.

  Table 1 / params/aircraft/table1.toml:  m = 1200 kg, S = 20 m^2, CL = CL_alpha * alpha with
  CL_alpha = 5.2 /rad (zero lift at alpha = 0), CD = CD0 + k CL^2 with CD0 = 0.015, k = 0.0442
  (k = 1/(pi e AR), AR = 8, e = 0.9), thrust = 10 kN x throttle along the body x axis.
  The lift, drag and stall values are properties (towplane/...) declared here with the Table 1 values;
  sim/aircraft.py overwrites them from the aircraft params at start, so XML and params cannot drift.

  What the paper leaves out (a light single, Cessna 172 class, scaled to 1200 kg and AR 8):
    span b = sqrt(8 x 20) = 12.649 m, mean chord c = S/b = 1.581 m;
    inertia Ixx 1300, Iyy 1800, Izz 2800 kg m^2 (C172 published values ~1285/1825/2667 kg m^2 at
    1043 kg, rounded up for the heavier aircraft); stability and control derivatives of C172 order
    (Roskam, Airplane Flight Dynamics, Appendix B), see the comments at each term.
  Lift has no elevator or pitch-rate term (CL depends on alpha only, as in the paper's point-mass model).

  Frames: structural x aft, y right, z up [m].  CG, aerodynamic reference point, thrust line and the
  tow point all sit at the CG, so thrust and cable tension make no moment about it.
  Sign conventions (inputs fcs/*-cmd-norm in [-1, 1]):
    elevator + = trailing edge down = nose down;  aileron + = roll right;
    rudder   + = trailing edge left = nose left.
-->
<fdm_config name="towplane" version="2.0" release="ALPHA">

  <fileheader>
    <author> towcable project </author>
    <description> Tow aircraft of Sgarioto et al. (2006), Table 1 </description>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 20.0 </wingarea>
    <wingspan unit="M"> 12.649 </wingspan>
    <chord unit="M"> 1.581 </chord>
    <htailarea unit="M2"> 3.4 </htailarea>
    <htailarm unit="M"> 4.6 </htailarm>
    <vtailarea unit="M2"> 1.8 </vtailarea>
    <vtailarm unit="M"> 4.6 </vtailarm>
    <location name="AERORP" unit="M"> <x> 2.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 1.5 </x> <y> 0.0 </y> <z> 0.6 </z> </location>
    <location name="VRP" unit="M"> <x> 2.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
  </metrics>

  <mass_balance>
    <ixx unit="KG*M2"> 1300.0 </ixx>
    <iyy unit="KG*M2"> 1800.0 </iyy>
    <izz unit="KG*M2"> 2800.0 </izz>
    <ixz unit="KG*M2"> 0.0 </ixz>
    <emptywt unit="KG"> 1200.0 </emptywt>
    <location name="CG" unit="M"> <x> 2.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
    <!-- mass trim: sim/aircraft.py sets it to (params mass - 1200 kg); it sits at the CG -->
    <pointmass name="ballast">
      <weight unit="KG"> 0.0 </weight>
      <location unit="M"> <x> 2.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
    </pointmass>
  </mass_balance>

  <!-- required by JSBSim; empty: no terrain contact (the aircraft flies, terrain is the sim's business) -->
  <ground_reactions/>

  <propulsion>
    <engine file="electric_10kN">
      <thruster file="direct">
        <location unit="M"> <x> 2.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
        <orient unit="DEG"> <roll> 0.0 </roll> <pitch> 0.0 </pitch> <yaw> 0.0 </yaw> </orient>
      </thruster>
    </engine>
  </propulsion>

  <!-- cable tension at the tow point (= CG): NED components set every step by sim/aircraft.py
       (magnitude 1, x/y/z = North/East/Down force in lbf) -->
  <external_reactions>
    <force name="tow" frame="LOCAL">
      <location unit="M"> <x> 2.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
      <direction> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </direction>
    </force>
  </external_reactions>

  <flight_control name="towplane">
    <channel name="Pitch">
      <summer name="fcs/pitch-trim-sum">
        <input> fcs/elevator-cmd-norm </input>
        <input> fcs/pitch-trim-cmd-norm </input>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </summer>
      <aerosurface_scale name="fcs/elevator-control">
        <input> fcs/pitch-trim-sum </input>
        <range> <min> -0.4363 </min> <max> 0.4363 </max> </range>  <!-- +-25 deg -->
      </aerosurface_scale>
      <actuator name="fcs/elevator-actuator">
        <input> fcs/elevator-control </input>
        <rate_limit> 1.57 </rate_limit>   <!-- 90 deg/s servo -->
        <output> fcs/elevator-pos-rad </output>
      </actuator>
    </channel>

    <channel name="Roll">
      <summer name="fcs/roll-trim-sum">
        <input> fcs/aileron-cmd-norm </input>
        <input> fcs/roll-trim-cmd-norm </input>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </summer>
      <aerosurface_scale name="fcs/aileron-control">
        <input> fcs/roll-trim-sum </input>
        <range> <min> -0.3491 </min> <max> 0.3491 </max> </range>  <!-- +-20 deg (differential) -->
      </aerosurface_scale>
      <actuator name="fcs/aileron-actuator">
        <input> fcs/aileron-control </input>
        <rate_limit> 1.57 </rate_limit>
        <output> fcs/aileron-pos-rad </output>
      </actuator>
    </channel>

    <channel name="Yaw">
      <summer name="fcs/yaw-trim-sum">
        <input> fcs/rudder-cmd-norm </input>
        <input> fcs/yaw-trim-cmd-norm </input>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </summer>
      <aerosurface_scale name="fcs/rudder-control">
        <input> fcs/yaw-trim-sum </input>
        <range> <min> -0.4363 </min> <max> 0.4363 </max> </range>  <!-- +-25 deg -->
      </aerosurface_scale>
      <actuator name="fcs/rudder-actuator">
        <input> fcs/rudder-control </input>
        <rate_limit> 1.57 </rate_limit>
        <output> fcs/rudder-pos-rad </output>
      </actuator>
    </channel>
  </flight_control>

  <aerodynamics>
    <!-- Table 1 values; overwritten from the aircraft params by sim/aircraft.py -->
    <property value="5.2"> towplane/cl-alpha-per-rad </property>
    <property value="0.015"> towplane/cd0 </property>
    <property value="0.0442"> towplane/induced-drag-k </property>
    <property value="0.2618"> towplane/alpha-stall-rad </property>
    <!-- lift-curve slope past the stall (CL falls from CL_max: 1.36 at 15 deg, 1.19 at 25 deg) -->
    <property value="-1.0"> towplane/cl-post-stall-per-rad </property>

    <function name="aero/towplane/CL">
      <description> CL = CL_alpha alpha for |alpha| below stall; past it CL falls slowly </description>
      <sum>
        <product>
          <p> towplane/cl-alpha-per-rad </p>
          <max>
            <product> <v> -1.0 </v> <p> towplane/alpha-stall-rad </p> </product>
            <min> <p> aero/alpha-rad </p> <p> towplane/alpha-stall-rad </p> </min>
          </max>
        </product>
        <product>
          <p> towplane/cl-post-stall-per-rad </p>
          <sum>
            <max> <v> 0.0 </v> <difference> <p> aero/alpha-rad </p> <p> towplane/alpha-stall-rad </p> </difference> </max>
            <min> <v> 0.0 </v> <sum> <p> aero/alpha-rad </p> <p> towplane/alpha-stall-rad </p> </sum> </min>
          </sum>
        </product>
      </sum>
    </function>

    <function name="aero/towplane/CD">
      <description> CD = CD0 + k CL^2 (Table 1 drag polar) </description>
      <sum>
        <p> towplane/cd0 </p>
        <product> <p> towplane/induced-drag-k </p> <p> aero/towplane/CL </p> <p> aero/towplane/CL </p> </product>
      </sum>
    </function>

    <axis name="LIFT">
      <function name="aero/force/Lift_alpha">
        <description> Lift: qbar S CL(alpha) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> aero/towplane/CL </p> </product>
      </function>
    </axis>

    <axis name="DRAG">
      <function name="aero/force/Drag_polar">
        <description> Drag: qbar S (CD0 + k CL^2) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> aero/towplane/CD </p> </product>
      </function>
      <function name="aero/force/Drag_beta">
        <description> Drag due to sideslip: CD_beta2 = 0.17 /rad^2 (zero at beta = 0) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> aero/beta-rad </p> <p> aero/beta-rad </p> <v> 0.17 </v> </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/Side_beta">
        <description> CY_beta = -0.39 /rad </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> aero/beta-rad </p> <v> -0.39 </v> </product>
      </function>
      <function name="aero/force/Side_r">
        <description> CY_r = 0.21 /rad (r b / 2V) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> aero/bi2vel </p> <p> velocities/r-aero-rad_sec </p> <v> 0.21 </v> </product>
      </function>
      <function name="aero/force/Side_dr">
        <description> CY_dr = 0.19 /rad </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> fcs/rudder-pos-rad </p> <v> 0.19 </v> </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/Roll_beta">
        <description> Cl_beta = -0.09 /rad (dihedral effect) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/bw-ft </p> <p> aero/beta-rad </p> <v> -0.09 </v> </product>
      </function>
      <function name="aero/moment/Roll_p">
        <description> Cl_p = -0.48 /rad (roll damping, p b / 2V) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/bw-ft </p> <p> aero/bi2vel </p> <p> velocities/p-aero-rad_sec </p> <v> -0.48 </v> </product>
      </function>
      <function name="aero/moment/Roll_r">
        <description> Cl_r = 0.08 /rad (r b / 2V) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/bw-ft </p> <p> aero/bi2vel </p> <p> velocities/r-aero-rad_sec </p> <v> 0.08 </v> </product>
      </function>
      <function name="aero/moment/Roll_da">
        <description> Cl_da = 0.18 /rad </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/bw-ft </p> <p> fcs/aileron-pos-rad </p> <v> 0.18 </v> </product>
      </function>
      <function name="aero/moment/Roll_dr">
        <description> Cl_dr = 0.015 /rad </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/bw-ft </p> <p> fcs/rudder-pos-rad </p> <v> 0.015 </v> </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/Pitch_0">
        <description> Cm_0 = 0.05 (elevator near neutral at cruise alpha) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/cbarw-ft </p> <v> 0.05 </v> </product>
      </function>
      <function name="aero/moment/Pitch_alpha">
        <description> Cm_alpha = -0.8 /rad (static margin 15 % of c with CL_alpha 5.2) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/cbarw-ft </p> <p> aero/alpha-rad </p> <v> -0.8 </v> </product>
      </function>
      <function name="aero/moment/Pitch_q">
        <description> Cm_q = -12.4 /rad (q c / 2V) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/cbarw-ft </p> <p> aero/ci2vel </p> <p> velocities/q-aero-rad_sec </p> <v> -12.4 </v> </product>
      </function>
      <function name="aero/moment/Pitch_alphadot">
        <description> Cm_alphadot = -5.2 /rad (alphadot c / 2V) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/cbarw-ft </p> <p> aero/ci2vel </p> <p> aero/alphadot-rad_sec </p> <v> -5.2 </v> </product>
      </function>
      <function name="aero/moment/Pitch_de">
        <description> Cm_de = -1.2 /rad </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/cbarw-ft </p> <p> fcs/elevator-pos-rad </p> <v> -1.2 </v> </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/Yaw_beta">
        <description> Cn_beta = 0.06 /rad (weathercock stability) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/bw-ft </p> <p> aero/beta-rad </p> <v> 0.06 </v> </product>
      </function>
      <function name="aero/moment/Yaw_p">
        <description> Cn_p = -0.03 /rad (p b / 2V) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/bw-ft </p> <p> aero/bi2vel </p> <p> velocities/p-aero-rad_sec </p> <v> -0.03 </v> </product>
      </function>
      <function name="aero/moment/Yaw_r">
        <description> Cn_r = -0.094 /rad (yaw damping, r b / 2V) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/bw-ft </p> <p> aero/bi2vel </p> <p> velocities/r-aero-rad_sec </p> <v> -0.094 </v> </product>
      </function>
      <function name="aero/moment/Yaw_da">
        <description> Cn_da = -0.02 /rad (adverse yaw) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/bw-ft </p> <p> fcs/aileron-pos-rad </p> <v> -0.02 </v> </product>
      </function>
      <function name="aero/moment/Yaw_dr">
        <description> Cn_dr = -0.065 /rad </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> metrics/bw-ft </p> <p> fcs/rudder-pos-rad </p> <v> -0.065 </v> </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
