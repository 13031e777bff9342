# blimp_recorder_node: --ros-args --params-file config/recorder.yaml
/**/blimp_recorder_node:   # any namespace (-r __ns:=/blimp2)
  ros__parameters:
    output_dir: ''           # '' = bags/blimp_YYYY_MM_DD-HH_MM_SS under the working directory
    topics:                  # contract topics, or name:pkg/msg/Type for others; relative names
      - blimp/state          # resolve in the node's namespace (/blimp/state at the root)
      - blimp/motor_cmd
      - blimp/learner/target
      - blimp/learner/jacobians
      - blimp/contact        # wall contacts (std_msgs/Header, stamped as the state that ends the period)
      - blimp/learner/model_map
      - /diagnostics
      - /clock
    chunk_size: 262144       # bytes; a chunk is committed to disk when it grows past this
    flush_period: 1.0        # s of wall time between commits (bounds the loss at kill -9); 0 = off
    fsync: false             # also fsync each commit (only power loss needs it)
    queue_depth: 1000        # subscription depth: a recorder that falls behind must not drop
    source_check_period: 1.0 # wall s between looks at each topic's publishers (kept in metadata.yaml); 0 = off
