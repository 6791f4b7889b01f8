# Four-wheel skid-steer rover like the paper's HEXMAN base (marstrav.sim.rover.RoverConfig).
# base_link: midpoint of the wheel centres, x forward, y left, z up (REP 103).
chassis:
  length_m: 0.70
  width_m: 0.40
  height_m: 0.20
  mass_kg: 30.0
  offset_z_m: 0.12  # chassis box centre above base_link
wheels:  # spheres: cleaner contact on an hfield than cylinders
  radius_m: 0.15
  mass_kg: 1.5
  wheelbase_m: 0.50
  track_m: 0.70
  # sliding, torsional, rolling; MuJoCo takes the larger of wheel and ground. 1.5 stands in
  # for grousers: at 1.0 the rover stalled at 0.3 m/s on bumps it crossed at 0.6-0.9 m/s
  # (12 of 80 default segments 'stuck'), though planned within the slope and step limits.
  friction: [1.5, 0.005, 0.0001]
drive:  # one velocity actuator per wheel
  velocity_gain_nms: 10.0
  max_torque_nm: 12.0
  max_wheel_speed_radps: 12.0
controller:  # pure pursuit at constant commanded speed
  speed_mps: 0.6
  lookahead_m: 1.2
  max_yaw_rate_rps: 0.8
  track_scale: 4.5  # effective track / track: skid steer slips in a turn
  yaw_rate_gain: 1.0
  goal_tolerance_m: 0.3
settle:  # placing the rover at a start pose
  duration_s: 1.5
  drop_m: 0.02
  max_speed_mps: 0.05
# Wheels sprung on the chassis: a slide joint along z per wheel hub, preloaded so the
# rover rests at the nominal wheel offsets (with pivot.enabled=false). Off: the springs
# met the label-quality targets too (cross-drive 0.53 x the constant, DTM oracle 0.79 x)
# but filtered out the grit that tells terrain units apart, and the table could no
# longer tell the model from the baselines (README, "Suspension"). 2.5 Hz and damping
# ratio 0.5: a stiff road-vehicle ride, chosen, not tuned.
suspension:
  enabled: false
  frequency_hz: 2.5   # sprung mass (a quarter of the chassis) on one spring
  damping_ratio: 0.5
  travel_m: 0.05      # +- from the static position
# An oscillating front axle: the front wheels on one beam that rolls about x at its centre
# (+- range_deg), as on tractors and many four-wheel field rovers. The chassis stands on
# three points (the rear wheels and the pivot), so all four wheels keep the ground on
# uneven terrain with no spring between the ground and the IMU. On this machine's
# default bags, against the rigid rover (README, "Rover: oscillating front axle"):
# label-quality cross-drive 0.630 -> 0.540 x the constant, DTM oracle 0.848 -> 0.784 x;
# full-model validation MAE 0.730 -> 0.705 x the constant. Exclusive with suspension.
pivot:
  enabled: true
  range_deg: 15.0     # the roll stop, against the chassis
  damping_nms: 0.5    # viscous, at the pivot
