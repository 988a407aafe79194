# The paper's scenario (Table 1, Section 4.1) with every state measured: joint encoder and gyro,
# and modal pick-offs of both assumed modes. ROS 2 params-file format: both nodes read the
# shared "/**" section (see the end for node-specific sections).
#
# Channels (sensors.*): name | kind | quantity | unit | topic / JointState entry / field
#   theta      | encoder            | joint angle theta       | rad   | joint_states / joint_1 / position
#   eta_1      | modal_displacement | modal coordinate eta_1  | m     | link_states / eta_1 / position
#   eta_2      | modal_displacement | modal coordinate eta_2  | m     | link_states / eta_2 / position
#   theta_dot  | gyro               | joint rate theta'       | rad/s | joint_states / joint_1 / velocity
#   eta_1_dot  | modal_velocity     | modal rate eta_1'       | m/s   | link_states / eta_1 / velocity
#   eta_2_dot  | modal_velocity     | modal rate eta_2'       | m/s   | link_states / eta_2 / velocity
# The joint torque tau [N m] travels as joint_states / joint_1 / effort.
/**:
  ros__parameters:
    sample_rate: 1000.0            # Hz (dt = 1 ms)
    plant:
      length: 1.0                  # L [m]
      density: 19.5                # rho [kg/m]
      youngs_modulus: 2.0e+10      # E [Pa]
      area_moment: 5.2e-07         # I [m^4]
      thickness: 0.05              # h [m]
      n_modes: 2
      damping_ratio: 0.0
      working_point: 0.5235987755982988   # theta0 = 30 deg [rad]
      coefficients: exact          # or "paper" for the printed set
    sensors:
      names: [theta, eta_1, eta_2, theta_dot, eta_1_dot, eta_2_dot]
      kinds: [encoder, modal_displacement, modal_displacement, gyro, modal_velocity, modal_velocity]
      positions: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      modes: [0, 1, 2, 0, 1, 2]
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
