<mujoco model="mjx_landing_humanoid">
  <compiler angle="radian" inertiafromgeom="false"/>

  <option timestep="0.0005" iterations="4" ls_iterations="4"/>

  <size nkey="1"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
  </visual>

  <asset>
    <texture type="2d" colorspace="auto" name="grid" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5" markrgb="0.8 0.8 0.8" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <geom name="floor" size="0 0 0.05" type="plane" contype="0" conaffinity="3" material="grid"/>
    <camera name="track" quat="0.766044 0.642788 0 0" pos="0 -3 1.2" mode="trackcom"/>
    <light name="sun" pos="0 -1 4" dir="0 0.242536 -0.970143" type="directional"/>
    <body name="pelvis" pos="0 0 0.86">
      <inertial pos="0 0 0" mass="7" diaginertia="0.0508667 0.0263667 0.0543667"/>
      <joint name="root" type="free"/>
      <geom name="pelvis_vis" size="0.08 0.13 0.07" type="box" contype="0" conaffinity="0" group="1" rgba="0.7 0.72 0.78 1"/>
      <geom name="pelvis_col" size="0.08 0.13 0.07" type="box" contype="0" conaffinity="0" group="3" rgba="0.8 0.3 0.3 0.4"/>
      <site name="imu" size="0.01"/>
      <body name="left_hip_yaw_link" pos="0 0.09 -0.08">
        <inertial pos="0 0 0.05" mass="1" diaginertia="0.00145833 0.00145833 0.00125"/>
        <joint name="left_hip_yaw" range="-0.5 0.8" armature="0.05" damping="1" limited="true"/>
        <geom name="left_hip_yaw_vis" size="0.05 0.05" pos="0 0 0.05" type="cylinder" contype="0" conaffinity="0" group="1" rgba="0.35 0.37 0.42 1"/>
        <body name="left_hip_roll_link">
          <inertial pos="0 0 0" mass="1.5" diaginertia="0.0016 0.00205 0.00205"/>
          <joint name="left_hip_roll" range="-0.4 0.8" armature="0.1" damping="1" axis="1 0 0" limited="true"/>
          <geom name="left_hip_roll_vis" size="0.05 0.04 0.04" type="box" contype="0" conaffinity="0" group="1" rgba="0.35 0.37 0.42 1"/>
          <body name="left_thigh">
            <inertial pos="0 0 -0.1575" mass="6" diaginertia="0.06665 0.06665 0.0108"/>
            <joint name="left_hip_pitch" range="-2 0.6" armature="0.1" damping="1" axis="0 1 0" limited="true"/>
            <geom name="left_thigh_vis" size="0.06 0.115" pos="0 0 -0.175" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.7 0.72 0.78 1"/>
            <body name="left_shank" pos="0 0 -0.35">
              <inertial pos="0 0 -0.14" mass="4" diaginertia="0.0433333 0.0433333 0.005"/>
              <joint name="left_knee" range="0 2.4" armature="0.1" damping="1" axis="0 1 0" limited="true"/>
              <geom name="left_shank_vis" size="0.05 0.125" pos="0 0 -0.175" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.7 0.72 0.78 1"/>
              <geom name="left_shank_col" size="0.05 0.0725" pos="0 0 -0.1225" type="capsule" contype="0" conaffinity="0" group="3" rgba="0.8 0.3 0.3 0.4"/>
              <body name="left_foot" pos="0 0 -0.35">
                <inertial pos="0.03 0 -0.048" mass="2" diaginertia="0.00346667 0.00913333 0.0104667"/>
                <joint name="left_ankle_pitch" range="-1 0.8" armature="0.05" damping="1" axis="0 1 0" limited="true"/>
                <joint name="left_ankle_roll" range="-0.5 0.5" armature="0.05" damping="1" axis="1 0 0" limited="true"/>
                <geom name="left_foot_vis" size="0.11 0.06 0.015" pos="0.03 0 -0.065" type="box" contype="0" conaffinity="0" group="1" rgba="0.25 0.25 0.3 1"/>
                <geom name="left_ankle_vis" size="0.035 0.025" pos="0 0 -0.025" type="cylinder" contype="0" conaffinity="0" group="1" rgba="0.35 0.37 0.42 1"/>
                <geom name="left_toe_l" size="0.01" pos="0.14 0.06 -0.07" conaffinity="0" group="2" rgba="0.9 0.5 0.1 1"/>
                <geom name="left_toe_r" size="0.01" pos="0.14 -0.06 -0.07" conaffinity="0" group="2" rgba="0.9 0.5 0.1 1"/>
                <geom name="left_heel_l" size="0.01" pos="-0.08 0.06 -0.07" conaffinity="0" group="2" rgba="0.9 0.5 0.1 1"/>
                <geom name="left_heel_r" size="0.01" pos="-0.08 -0.06 -0.07" conaffinity="0" group="2" rgba="0.9 0.5 0.1 1"/>
                <site name="left_ft" size="0.015" pos="0 0 -0.03"/>
                <site name="left_sole" size="0.01" pos="0.03 0 -0.08"/>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="right_hip_yaw_link" pos="0 -0.09 -0.08">
        <inertial pos="0 0 0.05" mass="1" diaginertia="0.00145833 0.00145833 0.00125"/>
        <joint name="right_hip_yaw" range="-0.8 0.5" armature="0.05" damping="1" limited="true"/>
        <geom name="right_hip_yaw_vis" size="0.05 0.05" pos="0 0 0.05" type="cylinder" contype="0" conaffinity="0" group="1" rgba="0.35 0.37 0.42 1"/>
        <body name="right_hip_roll_link">
          <inertial pos="0 0 0" mass="1.5" diaginertia="0.0016 0.00205 0.00205"/>
          <joint name="right_hip_roll" range="-0.8 0.4" armature="0.1" damping="1" axis="1 0 0" limited="true"/>
          <geom name="right_hip_roll_vis" size="0.05 0.04 0.04" type="box" contype="0" conaffinity="0" group="1" rgba="0.35 0.37 0.42 1"/>
          <body name="right_thigh">
            <inertial pos="0 0 -0.1575" mass="6" diaginertia="0.06665 0.06665 0.0108"/>
            <joint name="right_hip_pitch" range="-2 0.6" armature="0.1" damping="1" axis="0 1 0" limited="true"/>
            <geom name="right_thigh_vis" size="0.06 0.115" pos="0 0 -0.175" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.7 0.72 0.78 1"/>
            <body name="right_shank" pos="0 0 -0.35">
              <inertial pos="0 0 -0.14" mass="4" diaginertia="0.0433333 0.0433333 0.005"/>
              <joint name="right_knee" range="0 2.4" armature="0.1" damping="1" axis="0 1 0" limited="true"/>
              <geom name="right_shank_vis" size="0.05 0.125" pos="0 0 -0.175" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.7 0.72 0.78 1"/>
              <geom name="right_shank_col" size="0.05 0.0725" pos="0 0 -0.1225" type="capsule" contype="0" conaffinity="0" group="3" rgba="0.8 0.3 0.3 0.4"/>
              <body name="right_foot" pos="0 0 -0.35">
                <inertial pos="0.03 0 -0.048" mass="2" diaginertia="0.00346667 0.00913333 0.0104667"/>
                <joint name="right_ankle_pitch" range="-1 0.8" armature="0.05" damping="1" axis="0 1 0" limited="true"/>
                <joint name="right_ankle_roll" range="-0.5 0.5" armature="0.05" damping="1" axis="1 0 0" limited="true"/>
                <geom name="right_foot_vis" size="0.11 0.06 0.015" pos="0.03 0 -0.065" type="box" contype="0" conaffinity="0" group="1" rgba="0.25 0.25 0.3 1"/>
                <geom name="right_ankle_vis" size="0.035 0.025" pos="0 0 -0.025" type="cylinder" contype="0" conaffinity="0" group="1" rgba="0.35 0.37 0.42 1"/>
                <geom name="right_toe_l" size="0.01" pos="0.14 0.06 -0.07" conaffinity="0" group="2" rgba="0.9 0.5 0.1 1"/>
                <geom name="right_toe_r" size="0.01" pos="0.14 -0.06 -0.07" conaffinity="0" group="2" rgba="0.9 0.5 0.1 1"/>
                <geom name="right_heel_l" size="0.01" pos="-0.08 0.06 -0.07" conaffinity="0" group="2" rgba="0.9 0.5 0.1 1"/>
                <geom name="right_heel_r" size="0.01" pos="-0.08 -0.06 -0.07" conaffinity="0" group="2" rgba="0.9 0.5 0.1 1"/>
                <site name="right_ft" size="0.015" pos="0 0 -0.03"/>
                <site name="right_sole" size="0.01" pos="0.03 0 -0.08"/>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="waist" pos="0 0 0.07">
        <inertial pos="0 0 0.015" mass="1.2" diaginertia="0.00117 0.00117 0.00216"/>
        <joint name="trunk_yaw" range="-0.8 0.8" armature="0.1" damping="1" limited="true"/>
        <geom name="waist_vis" size="0.06 0.015" pos="0 0 0.015" type="cylinder" contype="0" conaffinity="0" group="1" rgba="0.35 0.37 0.42 1"/>
        <body name="torso" pos="0 0 0.03">
          <inertial pos="0 0 0.19" mass="14" diaginertia="0.273467 0.206267 0.1428"/>
          <joint name="trunk_pitch" range="-0.3 0.8" armature="0.1" damping="1" axis="0 1 0" limited="true"/>
          <geom name="torso_vis" size="0.09 0.15 0.19" pos="0 0 0.19" type="box" contype="0" conaffinity="0" group="1" rgba="0.7 0.72 0.78 1"/>
          <geom name="torso_col" size="0.09 0.15 0.19" pos="0 0 0.19" type="box" contype="0" conaffinity="0" group="3" rgba="0.8 0.3 0.3 0.4"/>
          <body name="head" pos="0 0 0.38">
            <inertial pos="0 0 0.12" mass="4" diaginertia="0.01296 0.01296 0.01296"/>
            <geom name="head_vis" size="0.09" pos="0 0 0.12" contype="0" conaffinity="0" group="1" rgba="0.7 0.72 0.78 1"/>
            <geom name="head_col" size="0.09" pos="0 0 0.12" contype="0" conaffinity="0" group="3" rgba="0.8 0.3 0.3 0.4"/>
          </body>
          <body name="left_shoulder_pitch_link" pos="0 0.2 0.33">
            <inertial pos="0 0 0" mass="0.5" diaginertia="0.0004608 0.0004608 0.0004608"/>
            <joint name="left_shoulder_pitch" range="-3 1" armature="0.02" damping="0.5" axis="0 1 0" limited="true"/>
            <geom name="left_shoulder_vis" size="0.048" contype="0" conaffinity="0" group="1" rgba="0.35 0.37 0.42 1"/>
            <body name="left_shoulder_roll_link">
              <inertial pos="0 0 -0.04" mass="0.5" diaginertia="0.000466667 0.000466667 0.0004"/>
              <joint name="left_shoulder_roll" range="-0.3 2.5" armature="0.02" damping="0.5" axis="1 0 0" limited="true"/>
              <body name="left_upper_arm">
                <inertial pos="0 0 -0.125" mass="2.5" diaginertia="0.0140208 0.0140208 0.002"/>
                <joint name="left_shoulder_yaw" range="-1.5 1.5" armature="0.02" damping="0.5" limited="true"/>
                <geom name="left_upper_arm_vis" size="0.04 0.085" pos="0 0 -0.125" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.7 0.72 0.78 1"/>
                <body name="left_forearm" pos="0 0 -0.25">
                  <inertial pos="0 0 -0.1375" mass="2.5" diaginertia="0.0137865 0.0137865 0.00153125"/>
                  <joint name="left_elbow" range="-2.4 0" armature="0.02" damping="0.5" axis="0 1 0" limited="true"/>
                  <geom name="left_forearm_vis" size="0.035 0.09" pos="0 0 -0.125" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.7 0.72 0.78 1"/>
                  <geom name="left_hand_vis" size="0.04" pos="0 0 -0.25" contype="0" conaffinity="0" group="1" rgba="0.7 0.72 0.78 1"/>
                  <geom name="left_hand_col" size="0.04" pos="0 0 -0.25" contype="0" conaffinity="0" group="3" rgba="0.8 0.3 0.3 0.4"/>
                </body>
              </body>
            </body>
          </body>
          <body name="right_shoulder_pitch_link" pos="0 -0.2 0.33">
            <inertial pos="0 0 0" mass="0.5" diaginertia="0.0004608 0.0004608 0.0004608"/>
            <joint name="right_shoulder_pitch" range="-3 1" armature="0.02" damping="0.5" axis="0 1 0" limited="true"/>
            <geom name="right_shoulder_vis" size="0.048" contype="0" conaffinity="0" group="1" rgba="0.35 0.37 0.42 1"/>
            <body name="right_shoulder_roll_link">
              <inertial pos="0 0 -0.04" mass="0.5" diaginertia="0.000466667 0.000466667 0.0004"/>
              <joint name="right_shoulder_roll" range="-2.5 0.3" armature="0.02" damping="0.5" axis="1 0 0" limited="true"/>
              <body name="right_upper_arm">
                <inertial pos="0 0 -0.125" mass="2.5" diaginertia="0.0140208 0.0140208 0.002"/>
                <joint name="right_shoulder_yaw" range="-1.5 1.5" armature="0.02" damping="0.5" limited="true"/>
                <geom name="right_upper_arm_vis" size="0.04 0.085" pos="0 0 -0.125" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.7 0.72 0.78 1"/>
                <body name="right_forearm" pos="0 0 -0.25">
                  <inertial pos="0 0 -0.1375" mass="2.5" diaginertia="0.0137865 0.0137865 0.00153125"/>
                  <joint name="right_elbow" range="-2.4 0" armature="0.02" damping="0.5" axis="0 1 0" limited="true"/>
                  <geom name="right_forearm_vis" size="0.035 0.09" pos="0 0 -0.125" type="capsule" contype="0" conaffinity="0" group="1" rgba="0.7 0.72 0.78 1"/>
                  <geom name="right_hand_vis" size="0.04" pos="0 0 -0.25" contype="0" conaffinity="0" group="1" rgba="0.7 0.72 0.78 1"/>
                  <geom name="right_hand_col" size="0.04" pos="0 0 -0.25" contype="0" conaffinity="0" group="3" rgba="0.8 0.3 0.3 0.4"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="left_hip_yaw" joint="left_hip_yaw" ctrlrange="-150 150" ctrllimited="true"/>
    <general name="left_hip_roll" joint="left_hip_roll" ctrlrange="-300 300" ctrllimited="true"/>
    <general name="left_hip_pitch" joint="left_hip_pitch" ctrlrange="-300 300" ctrllimited="true"/>
    <general name="left_knee" joint="left_knee" ctrlrange="-300 300" ctrllimited="true"/>
    <general name="left_ankle_pitch" joint="left_ankle_pitch" ctrlrange="-200 200" ctrllimited="true"/>
    <general name="left_ankle_roll" joint="left_ankle_roll" ctrlrange="-150 150" ctrllimited="true"/>
    <general name="right_hip_yaw" joint="right_hip_yaw" ctrlrange="-150 150" ctrllimited="true"/>
    <general name="right_hip_roll" joint="right_hip_roll" ctrlrange="-300 300" ctrllimited="true"/>
    <general name="right_hip_pitch" joint="right_hip_pitch" ctrlrange="-300 300" ctrllimited="true"/>
    <general name="right_knee" joint="right_knee" ctrlrange="-300 300" ctrllimited="true"/>
    <general name="right_ankle_pitch" joint="right_ankle_pitch" ctrlrange="-200 200" ctrllimited="true"/>
    <general name="right_ankle_roll" joint="right_ankle_roll" ctrlrange="-150 150" ctrllimited="true"/>
    <general name="trunk_yaw" joint="trunk_yaw" ctrlrange="-200 200" ctrllimited="true"/>
    <general name="trunk_pitch" joint="trunk_pitch" ctrlrange="-200 200" ctrllimited="true"/>
    <general name="left_shoulder_pitch" joint="left_shoulder_pitch" ctrlrange="-80 80" ctrllimited="true"/>
    <general name="left_shoulder_roll" joint="left_shoulder_roll" ctrlrange="-80 80" ctrllimited="true"/>
    <general name="left_shoulder_yaw" joint="left_shoulder_yaw" ctrlrange="-80 80" ctrllimited="true"/>
    <general name="left_elbow" joint="left_elbow" ctrlrange="-60 60" ctrllimited="true"/>
    <general name="right_shoulder_pitch" joint="right_shoulder_pitch" ctrlrange="-80 80" ctrllimited="true"/>
    <general name="right_shoulder_roll" joint="right_shoulder_roll" ctrlrange="-80 80" ctrllimited="true"/>
    <general name="right_shoulder_yaw" joint="right_shoulder_yaw" ctrlrange="-80 80" ctrllimited="true"/>
    <general name="right_elbow" joint="right_elbow" ctrlrange="-60 60" ctrllimited="true"/>
  </actuator>

  <sensor>
    <force site="left_ft" name="left_ft_force"/>
    <torque site="left_ft" name="left_ft_torque"/>
    <force site="right_ft" name="right_ft_force"/>
    <torque site="right_ft" name="right_ft_torque"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 0 0.81756 1 0 0 0 0 0 -0.35 0.7 -0.35 0 0 0 -0.35 0.7 -0.35 0 0 0 0 0.1 0 -0.3 0 -0.1 0 -0.3"/>
  </keyframe>
</mujoco>
