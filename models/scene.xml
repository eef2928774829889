<!--
  fwa-mj viewing scene: the ornithopter (ornithopter.xml, included unchanged) over a floor, with
  lights, a tracking camera and a keyframe at mid-stroke. For looking at the model:

      python -m mujoco.viewer --mjcf models/scene.xml

  The rig never loads this file: the MuJoCo plant flies ornithopter.xml and applies the flapping
  schedule and the aerodynamics itself (docs/design.md §9; models/README.md). Here MuJoCo alone
  simulates the model: no aerodynamics, the servos hold whatever ctrl says, so under gravity the
  aircraft drops onto the floor and rests on it (the contact pairs below; every aircraft geom is
  visual-only, contype = conaffinity = 0, so pairs are the only way anything touches the floor).

  The floor sits 0.3 m below the world origin: the rig's scenarios start at p_W = 0, and MuJoCo's
  viewer opens at qpos0 (fuselage at the origin, wings flat), so the aircraft starts above the
  floor. Load the keyframe "mid_stroke" (viewer: Simulation > Key) for the mid-stroke pose the
  plant fits its inertia at: flap = stroke bias (5 deg, tips up), wing pitch 0, at rest.
-->
<mujoco model="fwa_ornithopter_scene">
  <include file="ornithopter.xml"/>

  <statistic center="0 0 -0.05" extent="0.9"/>

  <visual>
    <headlight diffuse="0.3 0.3 0.3" ambient="0.2 0.2 0.2" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="-130" elevation="-20"/>
  </visual>

  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0"
             width="512" height="3072"/>
    <texture name="groundplane" type="2d" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"
              reflectance="0.2"/>
  </asset>

  <worldbody>
    <!-- key light from above and behind, fill from the front left (the model has "sun") -->
    <light name="key" pos="-1 1 3" dir="0.3 -0.3 -1" directional="true" diffuse="0.3 0.3 0.3"/>
    <light name="fill" pos="2 -2 2" dir="-1 1 -1" directional="true" diffuse="0.15 0.15 0.15"
           castshadow="false"/>
    <geom name="floor" type="plane" pos="0 0 -0.3" size="0 0 0.05" material="groundplane"
          contype="1" conaffinity="1" group="0"/>
    <!-- follows the aircraft's centre of mass (the world body's subtree is the aircraft), from
         behind, left and above -->
    <camera name="track" mode="trackcom" pos="-1.2 1.0 0.7" xyaxes="-0.64 -0.768 0 0.314 -0.262 0.913"/>
    <!-- fixed in the world, turning to keep the fuselage in view -->
    <camera name="watch" mode="targetbody" target="fuselage" pos="1.5 -1.5 0.6"/>
  </worldbody>

  <contact>
    <pair geom1="floor" geom2="fuselage_body"/>
    <pair geom1="floor" geom2="fuselage_nose"/>
    <pair geom1="floor" geom2="tail_boom"/>
    <pair geom1="floor" geom2="tail_horizontal"/>
    <pair geom1="floor" geom2="wing_left_membrane"/>
    <pair geom1="floor" geom2="wing_right_membrane"/>
  </contact>

  <keyframe>
    <!-- qpos: root (x y z, qw qx qy qz), flap_left, pitch_left, flap_right, pitch_right;
         flap = the stroke bias 5 deg = 0.0872665 rad on both wings (tip up positive).
         ctrl: force_x..moment_z (0), then the servos holding that pose. -->
    <key name="mid_stroke"
         qpos="0 0 0  1 0 0 0  0.0872665 0 0.0872665 0"
         qvel="0 0 0 0 0 0  0 0 0 0"
         ctrl="0 0 0 0 0 0  0.0872665 0.0872665 0 0"/>
  </keyframe>
</mujoco>
