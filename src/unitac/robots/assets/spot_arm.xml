<!--
  Boston Dynamics Spot with the Spot Arm and gripper, written for UniTac.

  Kinematics, joint limits, masses, centres of mass and principal inertias are the published figures
  of the Spot description (bdaiinstitute/spot_description, spot.urdf.xacro with arm:=true).
  Collision geometry is primitives (boxes, capsules, cylinders, spheres) fitted to the official
  collision meshes (least squares on their surface); scripts/compare_official.py measures the
  agreement.
  Body `body` is the robot frame (x forward, y left, z up) on a free joint. Joints carry the Spot
  SDK names (fl.hx ... arm0.f1x); the SDK's data-less arm0.hr0 is a fixed link here
  (arm_link_hr0). Feet are spheres with rubber-like friction. No floor (the simulator adds one)
  and no actuators (the simulator adds its controllers).
-->
<mujoco model="spot_arm">
  <compiler angle="radian" eulerseq="XYZ" autolimits="true" inertiafromgeom="false"/>
  <default>
    <!-- not published: small damping and rotor inertia for a stable simulation -->
    <joint damping="0.5" armature="0.01"/>
    <geom contype="1" conaffinity="1" condim="3" friction="0.6 0.02 0.001" density="0" rgba="0.95 0.8 0.1 1"/>
    <default class="leg">
      <geom rgba="0.2 0.2 0.2 1"/>
    </default>
    <default class="foot">
      <!-- Torsional friction (friction[1], a length: MuJoCo bounds the moment about the contact
        normal by it times the normal force; priority 1, so the feet's, not the floor's, is used).
        A rubber ball of R = 0.036 m on a rigid floor under F = 138 N (56.35 kg on four feet;
        80 N for the 33 kg body alone) has a Hertz patch of radius a = (3 F R / (4 E*))^(1/3),
        E* = E / (1 - 0.5^2), E 2-10 MPa: a = 6.5-11.2 mm (5.5-9.3 mm at 80 N). The Hertz
        pressure's torsional friction moment is (3 pi / 16) mu N a = 0.589 mu N a, so at mu 1 the
        coefficient is 3.9-6.6 mm (3.2-5.5 mm). MuJoCo's default 0.005 m lies in that range: it is
        used. (Before session 18: 0.02 m, 3-5x that, which carried the yaw moment of a push that
        no leg joint sees; docs/sim.md, docs/results.md "Session 18 (H1)".) -->
      <geom condim="6" friction="1.0 0.005 0.001" priority="1" rgba="0.1 0.1 0.1 1"/>
    </default>
    <default class="arm">
      <geom rgba="0.25 0.25 0.25 1"/>
    </default>
  </default>
  <worldbody>
    <body name="body" pos="0 0 0.52">
      <freejoint name="body_free"/>
      <inertial pos="0.006394396536052227 -9.812158532440662e-05 0.0009113792330026627" mass="32.86" diaginertia="0.13143999874591827 0.13143999874591827 0.13143999874591827"/>
      <geom name="body_c0" type="box" pos="0.0043 0 0.0116" size="0.3031 0.1158 0.0816"/>
      <geom name="body_c6" type="box" pos="0.40 0 0.035" size="0.045 0.08 0.035"/>
      <geom name="body_c5" type="box" pos="0.0043 0 -0.0773" size="0.3031 0.1 0.0173"/>
      <geom name="body_c1" type="box" pos="0.3379 0 -0.00455" size="0.0479 0.0981 0.09005"/>
      <geom name="body_c2" type="box" pos="-0.36 0 0.0019" size="0.07 0.0867 0.0739"/>
      <geom name="body_c3" type="box" pos="0.3943 -0.0006 -0.0065" euler="0 0.49 0" size="0.0334 0.0875 0.0806"/>
      <geom name="body_c4" type="box" pos="-0.3338 -0.0000 -0.0030" euler="0 2.24 0" size="0.0754 0.0998 0.0619"/>
      <site name="front_rail" pos="0.223 0 0.0805"/>
      <site name="rear_rail" pos="-0.223 0 0.0805"/>
      <body name="front_left_hip" pos="0.29785 0.05500 0">
        <inertial pos="-0.005374345928430557 0.012841847725212574 9.875232353806496e-05" euler="-0.716521349312305 0.02956473059648479 0.03655230014702582" mass="1.68" diaginertia="0.0021147398873455382 0.0018129577956607131 0.002265435737304666"/>
        <joint name="fl.hx" axis="1 0 0" range="-0.78539816339744827899 0.78539816339744827899"/>
        <body name="front_left_upper_leg" pos="0 0.110945 0">
          <inertial pos="0.005142373498529196 -0.0024323679972440004 -0.12100915610790253" euler="-0.26437828203369795 -0.04853174570753804 0.024046963096353124" mass="2.34" diaginertia="0.02755964961185679 0.027354914287651046 0.002848145546743553"/>
          <joint name="fl.hy" axis="0 1 0" range="-0.89884456477707963539 2.2951079663725435509"/>
          <geom name="fl_upper_c0" class="leg" type="capsule" fromto="0.0127 0.0056 -0.2858 -0.0010 -0.0065 0.0219" size="0.0633"/>
          <body name="front_left_lower_leg" pos="0.025 0 -0.3205">
            <inertial pos="0.00225794012658298 4.607596201822162e-05 -0.1800822913646698" euler="-0.007266925694167092 -0.009591807116834161 0.00035255970529224356" mass="0.35" diaginertia="0.003999022654901177 0.0040503157598010785 0.0001493402097647426"/>
            <joint name="fl.kn" axis="0 1 0" range="-2.7929 -0.254801"/>
            <geom name="fl_lower_c0" class="leg" type="capsule" fromto="0.002 0 0.03 0 0 -0.3" size="0.024"/>
            <geom name="fl_foot" class="foot" type="sphere" pos="0 0 -0.3365" size="0.036"/>
            <site name="front_left_foot_center" pos="0 0 -0.3365"/>
          </body>
        </body>
      </body>
      <body name="front_right_hip" pos="0.29785 -0.05500 0">
        <inertial pos="-0.005374345928430557 -0.012841847725212574 -9.875232353806496e-05" euler="0.7165213493123055 -0.02956473059648479 0.03655230014702582" mass="1.68" diaginertia="0.0021147398873455382 0.0018129577956607131 0.002265435737304666"/>
        <joint name="fr.hx" axis="1 0 0" range="-0.78539816339744827899 0.78539816339744827899"/>
        <body name="front_right_upper_leg" pos="0 -0.110945 0">
          <inertial pos="0.005142373498529196 0.0024323677644133568 -0.12100915610790253" euler="0.2643905306958363 -0.04853174688302708 -0.024046943559834943" mass="2.34" diaginertia="0.02755964678927691 0.02735491706466737 0.0028481453594764797"/>
          <joint name="fr.hy" axis="0 1 0" range="-0.89884456477707963539 2.2951079663725435509"/>
          <geom name="fr_upper_c0" class="leg" type="capsule" fromto="0.0129 -0.0055 -0.2858 -0.0010 0.0066 0.0217" size="0.0633"/>
          <body name="front_right_lower_leg" pos="0.025 0 -0.3205">
            <inertial pos="0.00225794012658298 4.607596201822162e-05 -0.1800822913646698" euler="-0.007266925694167092 -0.009591807116834161 0.00035255970529224356" mass="0.35" diaginertia="0.003999022654901177 0.0040503157598010785 0.0001493402097647426"/>
            <joint name="fr.kn" axis="0 1 0" range="-2.7929 -0.247563"/>
            <geom name="fr_lower_c0" class="leg" type="capsule" fromto="0.002 0 0.03 0 0 -0.3" size="0.024"/>
            <geom name="fr_foot" class="foot" type="sphere" pos="0 0 -0.3365" size="0.036"/>
            <site name="front_right_foot_center" pos="0 0 -0.3365"/>
          </body>
        </body>
      </body>
      <body name="rear_left_hip" pos="-0.29785 0.05500 0">
        <inertial pos="-0.005374345928430557 -0.012841847725212574 -9.875232353806496e-05" euler="0.7165213493123055 -0.02956473059648479 0.03655230014702582" mass="1.68" diaginertia="0.0021147398873455382 0.0018129577956607131 0.002265435737304666"/>
        <joint name="hl.hx" axis="1 0 0" range="-0.78539816339744827899 0.78539816339744827899"/>
        <body name="rear_left_upper_leg" pos="0 0.110945 0">
          <inertial pos="0.005142373498529196 -0.0024323679972440004 -0.12100915610790253" euler="-0.26437828203369795 -0.04853174570753804 0.024046963096353124" mass="2.34" diaginertia="0.02755964961185679 0.027354914287651046 0.002848145546743553"/>
          <joint name="hl.hy" axis="0 1 0" range="-0.89884456477707963539 2.2951079663725435509"/>
          <geom name="hl_upper_c0" class="leg" type="capsule" fromto="0.0127 0.0056 -0.2858 -0.0010 -0.0065 0.0219" size="0.0633"/>
          <body name="rear_left_lower_leg" pos="0.025 0 -0.3205">
            <inertial pos="0.00225794012658298 4.607596201822162e-05 -0.1800822913646698" euler="-0.007266925694167092 -0.009591807116834161 0.00035255970529224356" mass="0.35" diaginertia="0.003999022654901177 0.0040503157598010785 0.0001493402097647426"/>
            <joint name="hl.kn" axis="0 1 0" range="-2.7929 -0.267153"/>
            <geom name="hl_lower_c0" class="leg" type="capsule" fromto="0.002 0 0.03 0 0 -0.3" size="0.024"/>
            <geom name="hl_foot" class="foot" type="sphere" pos="0 0 -0.3365" size="0.036"/>
            <site name="rear_left_foot_center" pos="0 0 -0.3365"/>
          </body>
        </body>
      </body>
      <body name="rear_right_hip" pos="-0.29785 -0.05500 0">
        <inertial pos="-0.005374345928430557 -0.012841847725212574 -9.875232353806496e-05" euler="0.7165213493123055 -0.02956473059648479 0.03655230014702582" mass="1.68" diaginertia="0.0021147398873455382 0.0018129577956607131 0.002265435737304666"/>
        <joint name="hr.hx" axis="1 0 0" range="-0.78539816339744827899 0.78539816339744827899"/>
        <body name="rear_right_upper_leg" pos="0 -0.110945 0">
          <inertial pos="0.005142373498529196 0.0024323677644133568 -0.12100915610790253" euler="0.2643905306958363 -0.04853174688302708 -0.024046943559834943" mass="2.34" diaginertia="0.02755964678927691 0.02735491706466737 0.0028481453594764797"/>
          <joint name="hr.hy" axis="0 1 0" range="-0.89884456477707963539 2.2951079663725435509"/>
          <geom name="hr_upper_c0" class="leg" type="capsule" fromto="0.0129 -0.0055 -0.2858 -0.0010 0.0066 0.0217" size="0.0633"/>
          <body name="rear_right_lower_leg" pos="0.025 0 -0.3205">
            <inertial pos="0.00225794012658298 4.607596201822162e-05 -0.1800822913646698" euler="-0.007266925694167092 -0.009591807116834161 0.00035255970529224356" mass="0.35" diaginertia="0.003999022654901177 0.0040503157598010785 0.0001493402097647426"/>
            <joint name="hr.kn" axis="0 1 0" range="-2.7929 -0.257725"/>
            <geom name="hr_lower_c0" class="leg" type="capsule" fromto="0.002 0 0.03 0 0 -0.3" size="0.024"/>
            <geom name="hr_foot" class="foot" type="sphere" pos="0 0 -0.3365" size="0.036"/>
            <site name="rear_right_foot_center" pos="0 0 -0.3365"/>
          </body>
        </body>
      </body>
      <body name="arm_link_sh0" pos="0.292 0 0.188">
        <inertial pos="-0.012372709810733795 -4.5211403630673885e-05 -0.02103196457028389" euler="0.0013490340912847287 -0.15433618253071657 0.0066354181456347305" mass="2.3364000000000003" diaginertia="0.009014303010689815 0.005835102417829581 0.00778747846359954"/>
        <joint name="arm0.sh0" axis="0 0 1" range="-2.61799387799149441136 3.14159265358979311599"/>
        <geom name="sh0_c0" class="arm" type="cylinder" fromto="-0.0145 0.0017 -0.1038 -0.0117 -0.0005 -0.0522" size="0.0571"/>
        <geom name="sh0_c1" class="arm" type="cylinder" fromto="-0.0138 0.1014 0.0014 -0.0136 -0.1016 0.0004" size="0.0497"/>
        <body name="arm_link_sh1">
          <inertial pos="2.4176391889341176e-05 2.4116111490002368e-06 -1.0059113265015185e-05" euler="0.009910032200701302 -0.5123007314267984 0.002209016500439809" mass="0.2596" diaginertia="0.00020292766231464653 0.00017078637725384855 0.00020384964230406682"/>
          <joint name="arm0.sh1" axis="0 1 0" range="-3.14159265358979311599 0.52359877559829881565"/>
          <body name="arm_link_hr0">
            <geom name="hr0_c0" class="arm" type="capsule" fromto="0.0 0 0 0.338 0 0" size="0.035"/>
            <body name="arm_link_el0" pos="0.3385 0 0">
              <inertial pos="0.0553741455078125 0.00023603376757819206 0.04827198013663292" euler="-0.004185887288594259 -0.6136269547775202 -0.0004619387581783485" mass="0.725" diaginertia="0.0008215365829160558 0.0020047889807066404 0.0019722797759789395"/>
              <joint name="arm0.el0" axis="0 1 0" range="0 3.14159265358979311599"/>
              <geom name="el0_c0" class="arm" type="capsule" fromto="0.0919 -0.0003 0.0744 0.0139 0.0002 0.0210" size="0.0500"/>
              <body name="arm_link_el1" pos="0.40330 0 0.0750">
                <inertial pos="-0.1257835328578949 -0.013684478588402271 0.00010157923679798841" euler="-0.15027374227250867 -0.0007874585461915551 0.003728225436950172" mass="0.725" diaginertia="0.0006254807525240598 0.004402454711936095 0.004515915146038191"/>
                <joint name="arm0.el1" axis="1 0 0" range="-2.79252680319092716487 2.79252680319092716487"/>
                <geom name="el1_c0" class="arm" type="capsule" fromto="-0.226 0 0 -0.085 0 0" size="0.038"/>
                <geom name="el1_c1" class="arm" type="cylinder" pos="0 -0.0585 0" euler="1.5707963267948966 0 0" size="0.033 0.0095"/>
                <body name="arm_link_wr0">
                  <inertial pos="0.008210677653551102 -0.012051000259816647 3.143483627354726e-05" euler="-0.4951534907966386 0.0033720434077784134 0.020027599337697932" mass="0.98" diaginertia="0.0009851320696685427 0.0008916145765810678 0.0012354892751854467"/>
                  <joint name="arm0.wr0" axis="0 1 0" range="-1.83259571459404613236 1.83259571459404613236"/>
                  <geom name="wr0_c0" class="arm" type="capsule" fromto="0.005 -0.028 0 0.005 0.001 0" size="0.039"/>
                  <body name="arm_link_wr1">
                    <inertial pos="0.12516802549362183 0.00010137435310753062 -0.013997982256114483" euler="0.006393076449033863 0.2928526604761865 -0.022814984050994802" mass="0.785" diaginertia="0.00076741362048185 0.0017628124054271809 0.0016818105865345951"/>
                    <joint name="arm0.wr1" axis="1 0 0" range="-2.87979326579064354163 2.87979326579064354163"/>
                    <geom name="wr1_c0" class="arm" type="box" pos="0.1009 0.0000 -0.0100" size="0.0436 0.0400 0.0455"/>
                    <geom name="wr1_c1" class="arm" type="box" pos="0.1885 -0.0001 -0.0472" size="0.0413 0.0287 0.0099"/>
                    <site name="gripper_tip" pos="0.236 0 -0.048"/>
                    <body name="arm_link_fngr" pos="0.11745 0 0.014820">
                      <inertial pos="0.04787873849272728 -0.00020676758140325546 -0.01628788933157921" euler="0.0003416659657240473 0.3751670012784243 -0.004058661249495721" mass="0.2" diaginertia="0.0001439963634171048 0.0003007126997998294 0.0003912783268020657"/>
                      <joint name="arm0.f1x" axis="0 1 0" range="-1.57 0.0"/>
                      <geom name="fngr_c0" class="arm" type="box" pos="0.0904 -0.0007 -0.0348" size="0.0285 0.0315 0.0141"/>
                      <geom name="fngr_c1" class="arm" type="box" pos="0.0345 0.0371 -0.0098" size="0.0453 0.0075 0.0218"/>
                      <geom name="fngr_c2" class="arm" type="box" pos="0.0336 -0.0366 -0.0104" size="0.0438 0.0081 0.0216"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="body" body2="front_left_upper_leg"/>
    <exclude body1="body" body2="front_right_upper_leg"/>
    <exclude body1="body" body2="rear_left_upper_leg"/>
    <exclude body1="body" body2="rear_right_upper_leg"/>
    <exclude body1="body" body2="arm_link_sh0"/>
    <exclude body1="arm_link_sh0" body2="arm_link_hr0"/>
    <exclude body1="arm_link_hr0" body2="arm_link_el0"/>
    <exclude body1="arm_link_el0" body2="arm_link_el1"/>
    <exclude body1="arm_link_el1" body2="arm_link_wr0"/>
    <exclude body1="arm_link_wr0" body2="arm_link_wr1"/>
    <exclude body1="arm_link_wr1" body2="arm_link_fngr"/>
    <!-- stowed, the forearm lies folded against the shoulder and upper arm -->
    <exclude body1="arm_link_sh0" body2="arm_link_el1"/>
    <exclude body1="arm_link_hr0" body2="arm_link_el1"/>
  </contact>
</mujoco>
