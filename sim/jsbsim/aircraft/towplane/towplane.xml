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
    <!-- Post-stall shape (not in the paper; see the comment below): the normal-force coefficient of
         the fully separated wing, CN_90 (CN = CN_90 sin alpha), and the width over which the attached
         flow's lift and drag decay to the separated-flow values past the stall [rad]. -->
    <property value="2.0"> towplane/cn-separated </property>
    <property value="0.0698"> towplane/stall-decay-rad </property>

    <!--
      Lift and drag as functions of alpha only (a = |alpha|, odd CL and even CD: the wing has no
      camber in Table 1, so the negative stall mirrors the positive one at -alpha_stall).

        a <= alpha_s:  CL = CL_alpha a            CD = CD0 + k CL^2            (Table 1, exact)
        a >  alpha_s:  CL = CN_90 sin a cos a + [CL_alpha alpha_s - CN_90 sin alpha_s cos alpha_s] w
                       CD = CN_90 sin^2 a     + [CD0 + k CL_max^2 - CN_90 sin^2 alpha_s] w
                       w  = exp(-(a - alpha_s) / decay)

      CL_max = CL_alpha alpha_s at alpha_s (1.36 at 15 deg); past it the attached-flow lift decays over
      a few degrees (decay 4 deg: CL 1.20 at 16 deg, 0.89 at 20, 0.83 at 24, its minimum) onto the
      separated-flow (flat-plate) curve CL = CN_90 sin a cos a, CD = CN_90 sin^2 a (the resultant
      normal to the plate: CL 0.89 at 30 deg, 1.0 at 45; CD 0.50 at 30 deg, 2.0 at 90).  Both are
      continuous at alpha_s, CD increases monotonically with a.
      Source of the shape: the classical description of high-angle-of-attack wing data, e.g. the
      NACA 0012 measurements to 180 deg of Sheldahl & Klimas (Sandia report SAND80-2114, 1981) and the
      post-stall wind-tunnel data of NACA 44xx sections and wings by Ostowari & Naik (SERI, 1985): an
      abrupt loss of lift just past CL_max to a trough well below it (about 0.6-0.7 CL_max) 5-10 deg
      further on, after which lift and drag follow the flat-plate normal-force law, CN ~ 2 sin a for a thin 2-D plate (Hoerner, Fluid-Dynamic
      Drag, 1965: CD ~ 1.98 broadside).  CN_90 = 2 takes the 2-D plate: a finite wing of aspect ratio
      8 has ~1.25 broadside (Viterna & Corrigan 1982: 1.11 + 0.018 AR), which matters only beyond
      ~40 deg.  No hysteresis, no dynamic stall, no roll-off: the model is quasi-steady and symmetric.
    -->
    <function name="aero/towplane/alpha-abs-rad">
      <abs> <p> aero/alpha-rad </p> </abs>
    </function>

    <function name="aero/towplane/attached-weight">
      <description> w = exp(-(|alpha| - alpha_s)/decay) past the stall (unused below it) </description>
      <exp>
        <quotient>
          <difference> <p> towplane/alpha-stall-rad </p> <p> aero/towplane/alpha-abs-rad </p> </difference>
          <p> towplane/stall-decay-rad </p>
        </quotient>
      </exp>
    </function>

    <function name="aero/towplane/CL-abs">
      <description> CL(|alpha|): Table 1 below the stall, decaying to the separated-flow curve past it </description>
      <ifthen>
        <gt> <p> aero/towplane/alpha-abs-rad </p> <p> towplane/alpha-stall-rad </p> </gt>
        <sum>
          <product>
            <p> towplane/cn-separated </p>
            <sin> <p> aero/towplane/alpha-abs-rad </p> </sin>
            <cos> <p> aero/towplane/alpha-abs-rad </p> </cos>
          </product>
          <product>
            <p> aero/towplane/attached-weight </p>
            <difference>
              <product> <p> towplane/cl-alpha-per-rad </p> <p> towplane/alpha-stall-rad </p> </product>
              <product>
                <p> towplane/cn-separated </p>
                <sin> <p> towplane/alpha-stall-rad </p> </sin>
                <cos> <p> towplane/alpha-stall-rad </p> </cos>
              </product>
            </difference>
          </product>
        </sum>
        <product> <p> towplane/cl-alpha-per-rad </p> <p> aero/towplane/alpha-abs-rad </p> </product>
      </ifthen>
    </function>

    <function name="aero/towplane/CL">
      <description> CL(alpha) = sign(alpha) CL(|alpha|) </description>
      <product>
        <sign> <p> aero/alpha-rad </p> </sign>
        <p> aero/towplane/CL-abs </p>
      </product>
    </function>

    <function name="aero/towplane/CD">
      <description> CD = CD0 + k CL^2 (Table 1 polar) below the stall, decaying to CN_90 sin^2 alpha past it </description>
      <ifthen>
        <gt> <p> aero/towplane/alpha-abs-rad </p> <p> towplane/alpha-stall-rad </p> </gt>
        <sum>
          <product>
            <p> towplane/cn-separated </p>
            <sin> <p> aero/towplane/alpha-abs-rad </p> </sin>
            <sin> <p> aero/towplane/alpha-abs-rad </p> </sin>
          </product>
          <product>
            <p> aero/towplane/attached-weight </p>
            <sum>
              <p> towplane/cd0 </p>
              <product>
                <p> towplane/induced-drag-k </p>
                <p> towplane/cl-alpha-per-rad </p> <p> towplane/alpha-stall-rad </p>
                <p> towplane/cl-alpha-per-rad </p> <p> towplane/alpha-stall-rad </p>
              </product>
              <product>
                <v> -1.0 </v>
                <p> towplane/cn-separated </p>
                <sin> <p> towplane/alpha-stall-rad </p> </sin>
                <sin> <p> towplane/alpha-stall-rad </p> </sin>
              </product>
            </sum>
          </product>
        </sum>
        <sum>
          <p> towplane/cd0 </p>
          <product> <p> towplane/induced-drag-k </p> <p> aero/towplane/CL </p> <p> aero/towplane/CL </p> </product>
        </sum>
      </ifthen>
    </function>

    <axis name="LIFT">
      <function name="aero/force/Lift_alpha">
        <description> Lift: qbar S CL(alpha) </description>
        <product> <p> aero/qbar-psf </p> <p> metrics/Sw-sqft </p> <p> aero/towplane/CL </p> </product>
      </function>
    </axis>

    <axis name="DRAG">
      <function name="aero/force/Drag_polar">
        <description> Drag: qbar S CD(alpha) </description>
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
