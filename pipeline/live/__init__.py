"""The system live on a ROS 2 graph over DDS (Cyclone DDS, no ROS install): a frame source
(:mod:`pipeline.live.source`), a player of recordings (:mod:`pipeline.live.play`, ``python
-m pipeline play``), the DDS plumbing (:mod:`pipeline.live.dds`). See docs/teleop.md,
"Running live"."""
