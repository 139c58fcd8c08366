<mujoco model="softarm">
  <compiler angle="radian" inertiafromgeom="false"/>

  <option>
    <flag contact="disable"/>
  </option>

  <worldbody>
    <body name="base" quat="0.707107 0 0 0.707107">
      <geom name="base_clamp" size="0.006 0.025 0.012" pos="-0.006 0 0" type="box" contype="0" conaffinity="0" rgba="0.3 0.3 0.3 1"/>
      <geom name="base_halflink" size="0.0095 0.00165" pos="0.00165 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1"/>
      <site name="marker0" size="0.0105" rgba="0.15 0.35 0.95 1"/>
      <body name="seg0_link0" pos="0.0033 0 0">
        <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
        <joint name="seg0_hinge0" stiffness="0.30303" damping="0.0393939"/>
        <geom name="seg0_link0_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
        <body name="seg0_link1" pos="0.0066 0 0">
          <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
          <joint name="seg0_hinge1" stiffness="0.30303" damping="0.0393939"/>
          <geom name="seg0_link1_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
          <body name="seg0_link2" pos="0.0066 0 0">
            <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
            <joint name="seg0_hinge2" stiffness="0.30303" damping="0.0393939"/>
            <geom name="seg0_link2_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
            <body name="seg0_link3" pos="0.0066 0 0">
              <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
              <joint name="seg0_hinge3" stiffness="0.30303" damping="0.0393939"/>
              <geom name="seg0_link3_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
              <body name="seg0_link4" pos="0.0066 0 0">
                <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                <joint name="seg0_hinge4" stiffness="0.30303" damping="0.0393939"/>
                <geom name="seg0_link4_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
                <site name="marker1" size="0.0105" pos="0.0033 0 0" rgba="0.15 0.35 0.95 1"/>
                <body name="seg1_link0" pos="0.0066 0 0">
                  <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                  <joint name="seg1_hinge0" stiffness="0.30303" damping="0.0393939"/>
                  <geom name="seg1_link0_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                  <body name="seg1_link1" pos="0.0066 0 0">
                    <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                    <joint name="seg1_hinge1" stiffness="0.30303" damping="0.0393939"/>
                    <geom name="seg1_link1_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                    <body name="seg1_link2" pos="0.0066 0 0">
                      <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                      <joint name="seg1_hinge2" stiffness="0.30303" damping="0.0393939"/>
                      <geom name="seg1_link2_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                      <body name="seg1_link3" pos="0.0066 0 0">
                        <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                        <joint name="seg1_hinge3" stiffness="0.30303" damping="0.0393939"/>
                        <geom name="seg1_link3_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                        <body name="seg1_link4" pos="0.0066 0 0">
                          <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                          <joint name="seg1_hinge4" stiffness="0.30303" damping="0.0393939"/>
                          <geom name="seg1_link4_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                          <site name="marker2" size="0.0105" pos="0.0033 0 0" rgba="0.15 0.35 0.95 1"/>
                          <body name="seg2_link0" pos="0.0066 0 0">
                            <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                            <joint name="seg2_hinge0" stiffness="0.30303" damping="0.0393939"/>
                            <geom name="seg2_link0_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
                            <body name="seg2_link1" pos="0.0066 0 0">
                              <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                              <joint name="seg2_hinge1" stiffness="0.30303" damping="0.0393939"/>
                              <geom name="seg2_link1_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
                              <body name="seg2_link2" pos="0.0066 0 0">
                                <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                <joint name="seg2_hinge2" stiffness="0.30303" damping="0.0393939"/>
                                <geom name="seg2_link2_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
                                <body name="seg2_link3" pos="0.0066 0 0">
                                  <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                  <joint name="seg2_hinge3" stiffness="0.30303" damping="0.0393939"/>
                                  <geom name="seg2_link3_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
                                  <body name="seg2_link4" pos="0.0066 0 0">
                                    <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                    <joint name="seg2_hinge4" stiffness="0.30303" damping="0.0393939"/>
                                    <geom name="seg2_link4_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
                                    <site name="marker3" size="0.0105" pos="0.0033 0 0" rgba="0.15 0.35 0.95 1"/>
                                    <body name="seg3_link0" pos="0.0066 0 0">
                                      <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                      <joint name="seg3_hinge0" stiffness="0.30303" damping="0.0393939"/>
                                      <geom name="seg3_link0_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                                      <body name="seg3_link1" pos="0.0066 0 0">
                                        <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                        <joint name="seg3_hinge1" stiffness="0.30303" damping="0.0393939"/>
                                        <geom name="seg3_link1_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                                        <body name="seg3_link2" pos="0.0066 0 0">
                                          <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                          <joint name="seg3_hinge2" stiffness="0.30303" damping="0.0393939"/>
                                          <geom name="seg3_link2_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                                          <body name="seg3_link3" pos="0.0066 0 0">
                                            <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                            <joint name="seg3_hinge3" stiffness="0.30303" damping="0.0393939"/>
                                            <geom name="seg3_link3_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                                            <body name="seg3_link4" pos="0.0066 0 0">
                                              <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                              <joint name="seg3_hinge4" stiffness="0.30303" damping="0.0393939"/>
                                              <geom name="seg3_link4_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                                              <site name="marker4" size="0.0105" pos="0.0033 0 0" rgba="0.15 0.35 0.95 1"/>
                                              <body name="seg4_link0" pos="0.0066 0 0">
                                                <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                                <joint name="seg4_hinge0" stiffness="0.30303" damping="0.0393939"/>
                                                <geom name="seg4_link0_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
                                                <body name="seg4_link1" pos="0.0066 0 0">
                                                  <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                                  <joint name="seg4_hinge1" stiffness="0.30303" damping="0.0393939"/>
                                                  <geom name="seg4_link1_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
                                                  <body name="seg4_link2" pos="0.0066 0 0">
                                                    <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                                    <joint name="seg4_hinge2" stiffness="0.30303" damping="0.0393939"/>
                                                    <geom name="seg4_link2_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
                                                    <body name="seg4_link3" pos="0.0066 0 0">
                                                      <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                                      <joint name="seg4_hinge3" stiffness="0.30303" damping="0.0393939"/>
                                                      <geom name="seg4_link3_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
                                                      <body name="seg4_link4" pos="0.0066 0 0">
                                                        <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                                        <joint name="seg4_hinge4" stiffness="0.30303" damping="0.0393939"/>
                                                        <geom name="seg4_link4_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.93 0.55 0.2 1" mass="0"/>
                                                        <site name="marker5" size="0.0105" pos="0.0033 0 0" rgba="0.15 0.35 0.95 1"/>
                                                        <body name="seg5_link0" pos="0.0066 0 0">
                                                          <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                                          <joint name="seg5_hinge0" stiffness="0.30303" damping="0.0393939"/>
                                                          <geom name="seg5_link0_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                                                          <body name="seg5_link1" pos="0.0066 0 0">
                                                            <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                                            <joint name="seg5_hinge1" stiffness="0.30303" damping="0.0393939"/>
                                                            <geom name="seg5_link1_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                                                            <body name="seg5_link2" pos="0.0066 0 0">
                                                              <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                                              <joint name="seg5_hinge2" stiffness="0.30303" damping="0.0393939"/>
                                                              <geom name="seg5_link2_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                                                              <body name="seg5_link3" pos="0.0066 0 0">
                                                                <inertial pos="0.0033 0 0" mass="0.0054" diaginertia="6.17508e-07 4.7466e-07 1.82052e-07"/>
                                                                <joint name="seg5_hinge3" stiffness="0.30303" damping="0.0393939"/>
                                                                <geom name="seg5_link3_geom" size="0.0095 0.0033" pos="0.0033 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                                                                <body name="seg5_link4" pos="0.0066 0 0">
                                                                  <inertial pos="0.00165 0 0" mass="0.0027" diaginertia="3.08754e-07 2.29979e-07 8.36753e-08"/>
                                                                  <joint name="seg5_hinge4" stiffness="0.30303" damping="0.0393939"/>
                                                                  <geom name="seg5_link4_geom" size="0.0095 0.00165" pos="0.00165 0 0" quat="0.707107 0 -0.707107 0" type="capsule" contype="0" conaffinity="0" rgba="0.98 0.78 0.38 1" mass="0"/>
                                                                  <site name="marker6" size="0.0105" pos="0.0033 0 0" rgba="0.15 0.35 0.95 1"/>
                                                                </body>
                                                              </body>
                                                            </body>
                                                          </body>
                                                        </body>
                                                      </body>
                                                    </body>
                                                  </body>
                                                </body>
                                              </body>
                                            </body>
                                          </body>
                                        </body>
                                      </body>
                                    </body>
                                  </body>
                                </body>
                              </body>
                            </body>
                          </body>
                        </body>
                      </body>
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

  <tendon>
    <fixed name="seg0_bend" springlength="0">
      <joint joint="seg0_hinge0" coef="1"/>
      <joint joint="seg0_hinge1" coef="1"/>
      <joint joint="seg0_hinge2" coef="1"/>
      <joint joint="seg0_hinge3" coef="1"/>
      <joint joint="seg0_hinge4" coef="1"/>
    </fixed>
    <fixed name="seg1_bend" springlength="0">
      <joint joint="seg1_hinge0" coef="1"/>
      <joint joint="seg1_hinge1" coef="1"/>
      <joint joint="seg1_hinge2" coef="1"/>
      <joint joint="seg1_hinge3" coef="1"/>
      <joint joint="seg1_hinge4" coef="1"/>
    </fixed>
    <fixed name="seg2_bend" springlength="0">
      <joint joint="seg2_hinge0" coef="1"/>
      <joint joint="seg2_hinge1" coef="1"/>
      <joint joint="seg2_hinge2" coef="1"/>
      <joint joint="seg2_hinge3" coef="1"/>
      <joint joint="seg2_hinge4" coef="1"/>
    </fixed>
    <fixed name="seg3_bend" springlength="0">
      <joint joint="seg3_hinge0" coef="1"/>
      <joint joint="seg3_hinge1" coef="1"/>
      <joint joint="seg3_hinge2" coef="1"/>
      <joint joint="seg3_hinge3" coef="1"/>
      <joint joint="seg3_hinge4" coef="1"/>
    </fixed>
    <fixed name="seg4_bend" springlength="0">
      <joint joint="seg4_hinge0" coef="1"/>
      <joint joint="seg4_hinge1" coef="1"/>
      <joint joint="seg4_hinge2" coef="1"/>
      <joint joint="seg4_hinge3" coef="1"/>
      <joint joint="seg4_hinge4" coef="1"/>
    </fixed>
    <fixed name="seg5_bend" springlength="0">
      <joint joint="seg5_hinge0" coef="1"/>
      <joint joint="seg5_hinge1" coef="1"/>
      <joint joint="seg5_hinge2" coef="1"/>
      <joint joint="seg5_hinge3" coef="1"/>
      <joint joint="seg5_hinge4" coef="1"/>
    </fixed>
  </tendon>

  <actuator>
    <general name="seg0_moment" tendon="seg0_bend"/>
    <general name="seg1_moment" tendon="seg1_bend"/>
    <general name="seg2_moment" tendon="seg2_bend"/>
    <general name="seg3_moment" tendon="seg3_bend"/>
    <general name="seg4_moment" tendon="seg4_bend"/>
    <general name="seg5_moment" tendon="seg5_bend"/>
    <general name="marker1_drag_x" site="marker1" biastype="affine" gainprm="0" biasprm="0 0 -0.02"/>
    <general name="marker1_drag_y" site="marker1" gear="0 1" biastype="affine" gainprm="0" biasprm="0 0 -0.02"/>
    <general name="marker2_drag_x" site="marker2" biastype="affine" gainprm="0" biasprm="0 0 -0.02"/>
    <general name="marker2_drag_y" site="marker2" gear="0 1" biastype="affine" gainprm="0" biasprm="0 0 -0.02"/>
    <general name="marker3_drag_x" site="marker3" biastype="affine" gainprm="0" biasprm="0 0 -0.02"/>
    <general name="marker3_drag_y" site="marker3" gear="0 1" biastype="affine" gainprm="0" biasprm="0 0 -0.02"/>
    <general name="marker4_drag_x" site="marker4" biastype="affine" gainprm="0" biasprm="0 0 -0.02"/>
    <general name="marker4_drag_y" site="marker4" gear="0 1" biastype="affine" gainprm="0" biasprm="0 0 -0.02"/>
    <general name="marker5_drag_x" site="marker5" biastype="affine" gainprm="0" biasprm="0 0 -0.02"/>
    <general name="marker5_drag_y" site="marker5" gear="0 1" biastype="affine" gainprm="0" biasprm="0 0 -0.02"/>
    <general name="marker6_drag_x" site="marker6" biastype="affine" gainprm="0" biasprm="0 0 -0.02"/>
    <general name="marker6_drag_y" site="marker6" gear="0 1" biastype="affine" gainprm="0" biasprm="0 0 -0.02"/>
  </actuator>

  <sensor>
    <framepos objtype="site" objname="marker0" name="marker0_pos"/>
    <framepos objtype="site" objname="marker1" name="marker1_pos"/>
    <framepos objtype="site" objname="marker2" name="marker2_pos"/>
    <framepos objtype="site" objname="marker3" name="marker3_pos"/>
    <framepos objtype="site" objname="marker4" name="marker4_pos"/>
    <framepos objtype="site" objname="marker5" name="marker5_pos"/>
    <framepos objtype="site" objname="marker6" name="marker6_pos"/>

    <tendonpos tendon="seg0_bend" name="seg0_bend_angle"/>

    <tendonpos tendon="seg1_bend" name="seg1_bend_angle"/>

    <tendonpos tendon="seg2_bend" name="seg2_bend_angle"/>

    <tendonpos tendon="seg3_bend" name="seg3_bend_angle"/>

    <tendonpos tendon="seg4_bend" name="seg4_bend_angle"/>

    <tendonpos tendon="seg5_bend" name="seg5_bend_angle"/>
  </sensor>
</mujoco>
