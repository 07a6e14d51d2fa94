# The paper's two-strand scene (figs. 3 and 4): two strands of 9 particles hanging from a bar,
# wet toward the tips, so that cohesion pulls the tips together first.
# Start: ros2 run wethair_ros wethair_node --ros-args --params-file config/two_strands.yaml
/**:
  ros__parameters:
    groom.kind: "two_strands"
    # The exact pair sums and the minimum distance: the volume's cells (6 mm) cannot hold the
    # 2 mm contact of figure 3, and two strands are never dense enough for its packing push.
    interactions: "pairs"
    collision.packing: false
    rate_hz: 30.0
    substeps: 2
    groom.particles_per_strand: 9
    groom.length: 0.25
    wetness.initial: 1.0
    wetness.tip_exponent: 1.0
    # One neighbour strand instead of the dozens around a particle on a scalp: eq. 1 needs a
    # larger U_atten to pull the pair together within a few seconds.
    cohesion.u_atten: 5.0
    adaptive.angle_deg: 10.0
    markers.decimation: 1
    rerun.path: "two_strands.rrd"
    rerun.decimation: 1
