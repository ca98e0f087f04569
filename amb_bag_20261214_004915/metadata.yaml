rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    recorder: amb_balancing.recorder_node
  duration:
    nanoseconds: 3501515864
  files:
  - duration:
      nanoseconds: 3501515864
    message_count: 53
    path: amb_bag_20261214_004915.mcap
    starting_time:
      nanoseconds_since_epoch: 1797209356520176546
  message_count: 53
  relative_file_paths:
  - amb_bag_20261214_004915.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797209356520176546
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 3
    topic_metadata:
      name: amb/controller_status
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: transient_local
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: amb_interfaces/msg/ControllerStatus
      type_description_hash: 
        RIHS01_54c6bfadc7b6a6f81071641f8a25a6dbefc16a908fa528706f2ea5e9e8eed7fa
  - message_count: 9
    topic_metadata:
      name: amb/rotor_angle
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: amb_interfaces/msg/RotorAngle
      type_description_hash: 
        RIHS01_1cdeb505ac25228fdbce0b744140b68cafcc16681cb6646d1eb0ef68a2f67be5
  - message_count: 9
    topic_metadata:
      name: amb/displacement
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: amb_interfaces/msg/Displacement
      type_description_hash: 
        RIHS01_e087b7c8b1c4a58c8838bd130ecaa99fd8f84cc806eb6c3efda91bd89752ad75
  - message_count: 9
    topic_metadata:
      name: amb/coil_currents
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: amb_interfaces/msg/CoilCurrents
      type_description_hash: 
        RIHS01_902d9fa9d8a58e92ed587a9446431333ba752c8b2ae131eb749cd360ee06de5b
  - message_count: 9
    topic_metadata:
      name: amb/true_displacement
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: amb_interfaces/msg/Displacement
      type_description_hash: 
        RIHS01_e087b7c8b1c4a58c8838bd130ecaa99fd8f84cc806eb6c3efda91bd89752ad75
  - message_count: 1
    topic_metadata:
      name: /clock
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: rosgraph_msgs/msg/Clock
      type_description_hash: 
        RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
  - message_count: 10
    topic_metadata:
      name: amb/current_command
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: amb_interfaces/msg/CurrentCommand
      type_description_hash: 
        RIHS01_2853c5a395f8e1c9cb1d0bc4ed3dff90772210919893d6384a86ce80c74bf546
  - message_count: 3
    topic_metadata:
      name: amb/plant_events
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: volatile
        history: keep_all
        lifespan:
          nsec: 0
          sec: 0
        liveliness: system_default
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: amb_interfaces/msg/PlantEvent
      type_description_hash: 
        RIHS01_700ef57cd0cee02e76dad0f078a1b68fb57532592402010c1d7763f929aa959a
  version: 9
