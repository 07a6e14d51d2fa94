# Parameters of the wethair node, every one at its default, with what it means.
# Start: ros2 run wethair_ros wethair_node --ros-args --params-file config/wethair.yaml
# Generated from wethair_ros/parameters.py by wethair_ros/tools/gen_config.py.
/**:
  ros__parameters:

    # simulation steps per second (wall clock) [Hz] range 1 .. 1000
    rate_hz: 60.0
    # simulated time per step at most: beyond it (a machine that cannot hold rate_hz) the hair is carried with the head and the simulation falls behind the wall clock [s] range 0.001 .. 10
    max_step: 0.1
    # frame of every published message and of the head pose
    frame_id: "world"
    # DFTL substeps per period 1/rate_hz: a step simulates the real time since the last one in whole substeps of 1/(rate_hz x substeps) range 1 .. 32
    substeps: 1
    # threads of the simulation kernels. auto: the node times its steps on each count (1 to 4; on more cores 1, 2, 4, ... and all), keeps the fastest, the fewest within 5 %, and times them again every 15 s and when the step cost moves by a quarter (load on shared cores came or went; the physics is the same on any count). A number: that many (0 = all numba has, one per core); fewer leave cores to the rest of the robot range 0 .. 1024
    threads: "auto"

    # two_strands (paper figs. 3-4), scalp (Fibonacci cap), file (.hair, or USD by its extension), usd, or bundle (a disc of roots under the head, hanging free: figure 5) one of two_strands | scalp | file | usd | bundle (read-only)
    groom.kind: "scalp"
    # groom file: Cem Yuksel .hair, or USD (.usd/.usda/.usdc) BasisCurves (read-only)
    groom.file: ""
    # head: scale and move the groom so its roots lie on the head; none: as given, with file_scale, file_up_axis and file_offset one of head | none (read-only)
    groom.file_fit: "head"
    # metres per unit of a .hair file (0.01: centimetres), with file_fit none range 1e-06 .. 1000 (read-only)
    groom.file_scale: 0.01
    # x, y, z added to the groom after scaling, with file_fit none [m] range -100 .. 100 (read-only)
    groom.file_offset: [0.0, 0.0, 0.0]
    # up axis of a .hair file (turned to REP-103 Z up; USD files carry their own) one of +x | -x | +y | -y | +z | -z (read-only)
    groom.file_up_axis: "+z"
    # file grooms: particle spacing along a strand, so short strands get few particles (3 at least) and long ones many (256 at most); 0: particles_per_strand each [m] range 0 .. 0.5 (read-only)
    groom.segment_length: 0.008
    # guide strands on the scalp cap (file: at most this many) range 1 .. 100000 (read-only)
    groom.strands: 1000
    # guide particles per strand (root included; file grooms: with segment_length 0) range 3 .. 256 (read-only)
    groom.particles_per_strand: 12
    # strand length [m] range 0.005 .. 5 (read-only)
    groom.length: 0.25
    # roots cover the cap up to this polar angle from the crown [deg] range 1 .. 180 (read-only)
    groom.cap_angle_deg: 110.0
    # helix radius of curly hair (0 = straight) [m] range 0 .. 0.1 (read-only)
    groom.curl_radius: 0.0
    # helix turns along a curly strand range 0 .. 50 (read-only)
    groom.curl_turns: 3.0
    # random seed of the groom (jitter of roots and lengths) range 0 .. 2.14748e+09 (read-only)
    groom.seed: 7
    # radius of the disc of roots of groom.kind 'bundle' [m] range 0.001 .. 1 (read-only)
    groom.bundle_radius: 0.02
    # particle radius r (collision and cohesion R = r_a + r_b) [m] range 1e-05 .. 0.05 (read-only)
    groom.hair_radius: 0.001

    # head sphere radius (ellipsoid: the z semi-axis) [m] range 0.01 .. 2 (read-only)
    head.radius: 0.1
    # ellipsoid x semi-axis as a multiple of head.radius range 0.2 .. 5 (read-only)
    head.scale_x: 1.0
    # ellipsoid y semi-axis as a multiple of head.radius range 0.2 .. 5 (read-only)
    head.scale_y: 1.0
    # fraction of tangential motion removed on head contact range 0 .. 1
    head.friction: 0.3

    # gravity along -z of frame_id [m/s^2] range 0 .. 100
    dynamics.gravity: 9.81
    # DFTL velocity correction s_damp range 0 .. 1
    dynamics.s_damp: 0.9
    # velocity damping rate (dry) [1/s] range 0 .. 100
    dynamics.damping: 1.0
    # rate at which a particle's velocity relative to its leader decays (damps bends, not the swing) [1/s] range 0 .. 10000
    dynamics.internal_friction: 30.0
    # bending stiffness toward the rest shape at the root (fraction per 1/60 s) range 0 .. 1
    dynamics.stiffness_root: 0.6
    # bending stiffness at the tip range 0 .. 1
    dynamics.stiffness_tip: 0.02
    # shape of the root-to-tip stiffness profile range 0.1 .. 10
    dynamics.stiffness_exponent: 1.5
    # a particle faster than this resets its strand (fault guard) [m/s] range 0.1 .. 10000
    dynamics.max_speed: 50.0

    # hair-hair terms (eqs. 1 and 3 between strands) by exact pair sums, or from a splatted volume (linear in the hair; density a few % off, the pull of eq. 1 about 0.8 of the sum; docs/physics.md) one of pairs | volume
    interactions: "volume"

    # density support alpha * d0 (eq. 3) range 0.5 .. 16
    density.alpha: 4.0

    # cohesion between wet strands (eq. 1)
    cohesion.enabled: true
    # adhesion coefficient delta (eq. 1) range 0 .. 10
    cohesion.delta: 0.08
    # U_atten: scale of cohesion for hair in water (eq. 1) range 0 .. 1e+06
    cohesion.u_atten: 0.6
    # reading of the kernel C(r) of eq. 2 one of shifted | remapped | literal
    cohesion.kernel: "shifted"
    # kernel radius h of eq. 2 [m] range 0.0001 .. 1
    cohesion.h: 0.016
    # eq. 1's density at most this multiple of the particle's mass (without a cap dense clumps pull ever harder and blow up) range 1 .. 100
    cohesion.rho_max: 2.0
    # S_mean of eq. 1: pair mean or global mean saturation one of pair | global
    cohesion.s_mean: "pair"
    # liquid-bridge drag: rate at which the relative motion of wet neighbouring strands decays [1/s] range 0 .. 10000
    cohesion.drag: 20.0

    # keep particles of different strands at least R apart
    collision.strands: true
    # volume path: strands kept apart by the volume alone (a push where the other strands are denser than where the pull ends) instead of the minimum distance and bridges' drag over contact lists: linear in the hair, but strands in a clump come closer than R (docs/physics.md)
    collision.packing: true

    # initial wetness target (0 dry .. 1 soaked) range 0 .. 1
    wetness.initial: 0.0
    # saturation profile root->tip: S = target * s^exponent (fig. 1b) range 0 .. 10
    wetness.tip_exponent: 1.0
    # rate saturation approaches the target [1/s] range 0 .. 100
    wetness.absorption_rate: 1.0
    # evaporation rate [1/s] range 0 .. 100
    wetness.drying_rate: 0.02
    # diffusion along a strand [1/s] range 0 .. 100
    wetness.diffusion_along: 0.5
    # diffusion between touching strands [1/s] range 0 .. 100
    wetness.diffusion_across: 0.05
    # flow toward the tip per unit of downward slope [1/s] range 0 .. 100
    wetness.gravity_flow: 0.2
    # tip saturation above which water drips range 0 .. 1
    wetness.capacity: 0.95
    # mass = m_dry * (1 + mass_gain * S) range 0 .. 10
    wetness.mass_gain: 1.0
    # stiffness *= 1 + stiffness_gain * S range 0 .. 10
    wetness.stiffness_gain: 0.5
    # damping *= 1 + damping_gain * S range 0 .. 10
    wetness.damping_gain: 1.0

    # Bezier refinement of bending wet strands (paper II.2)
    adaptive.enabled: true
    # bend angle that switches refinement on [deg] range 0 .. 180
    adaptive.angle_deg: 10.0
    # refinement switches off below angle_deg - this [deg] range 0 .. 90
    adaptive.hysteresis_deg: 2.0
    # refined particles per guide segment at most range 1 .. 32
    adaptive.max_per_segment: 4
    # refined particles in total at most range 0 .. 1e+07 (read-only)
    adaptive.budget: 65536

    # render strands drawn around each guide, interpolated from the nearest guides and gathered into clumps when wet (0 = none) range 0 .. 64 (read-only)
    render.strands_per_guide: 10
    # pull of a soaked render strand toward its clump guide at the tip (0 = interpolated only, 1 = onto the guide) range 0 .. 1
    render.gather: 0.85

    # publish hair/points every n-th step (0 = never) range 0 .. 1000
    points.decimation: 1

    # publish hair/markers every n-th step (0 = never) range 0 .. 1000
    markers.decimation: 2
    # strands drawn in hair/markers (evenly picked) range 0 .. 100000
    markers.max_strands: 1000

    # seconds between /diagnostics messages [s] range 0.1 .. 60
    diagnostics.period: 1.0

    # a head jump larger than this resets the strands at the new pose [m] range 0 .. 100
    pose.teleport_distance: 0.5
    # poses stamped further than this in the future are rejected [s] range 0 .. 3600
    pose.max_future: 1.0
    # reject poses whose header.frame_id is set and differs from frame_id
    pose.check_frame: true

    # publish hair/render_markers every n-th step (0 = never) range 0 .. 1000
    render.markers_decimation: 0
    # render strands drawn in hair/render_markers (evenly picked) range 0 .. 1e+06
    render.markers_max_strands: 2000

    # file, spawn, connect, serve or none one of file | spawn | connect | serve | none (read-only)
    rerun.mode: "file"
    # recording file for rerun.mode 'file' (read-only)
    rerun.path: "wethair.rrd"
    # viewer for rerun.mode 'connect' (read-only)
    rerun.url: "rerun+http://127.0.0.1:9876/proxy"
    # address for rerun.mode 'serve' (read-only)
    rerun.bind: "127.0.0.1"
    # log every n-th step (12: 5 frames per second at 60 Hz) range 1 .. 1000
    rerun.decimation: 12
    # strands logged per frame (evenly picked) range 0 .. 100000
    rerun.max_strands: 200
    # render strands logged per frame, of the logged strands' (evenly picked) range 0 .. 1e+06
    rerun.max_render_strands: 1000
