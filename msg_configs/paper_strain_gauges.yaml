# The paper's plant observed by a joint encoder, a joint rate gyro and three strain gauges on
# the link surface (h = 0.05 m section; strain = -(h/2) w''(x)).
#
# Channels (sensors.*): name | kind | quantity | unit | topic / JointState entry / field
#   theta      | encoder | joint angle theta          | rad   | joint_states / joint_1 / position
#   theta_dot  | gyro    | joint rate theta'          | rad/s | joint_states / joint_1 / velocity
#   strain_1   | strain  | surface strain at x = 0.1 m | m/m  | link_states / strain_1 / position
#   strain_2   | strain  | surface strain at x = 0.4 m | m/m  | link_states / strain_2 / position
#   strain_3   | strain  | surface strain at x = 0.7 m | m/m  | link_states / strain_3 / position
# The joint torque tau [N m] travels as joint_states / joint_1 / effort.
/**:
  ros__parameters:
    sample_rate: 1000.0
    plant:
      length: 1.0
      density: 19.5
      youngs_modulus: 2.0e+10
      area_moment: 5.2e-07
      thickness: 0.05
      n_modes: 2
      damping_ratio: 0.0
      working_point: 0.5235987755982988
      coefficients: exact
    sensors:
      names: [theta, theta_dot, strain_1, strain_2, strain_3]
      kinds: [encoder, gyro, strain, strain, strain]
      positions: [0.0, 0.0, 0.1, 0.4, 0.7]
      modes: [0, 0, 0, 0, 0]
# Node-specific parameters (a simulator's payload.*, an identifier's identification.*) go in
# sections keyed "/**/simulator" and "/**/identifier" (these nodes in any namespace; a plain
# "identifier:" key matches /identifier only). rcl applies such a section after "/**", so it
# also beats a plain `-p name:=value` on the command line; these files leave every
# node-specific parameter at its default (payload.mass 100.0 kg, identification.method paper)
# so that `-p identification.method:=ml` or `-p payload.mass:=150.0` takes effect:
#
# /**/identifier:
#   ros__parameters:
#     identification:
#       method: paper
