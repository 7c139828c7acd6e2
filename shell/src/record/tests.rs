//! What a run's recording holds, read back.

use super::*;
use untether_core::kinematics::LITTLEDOG;
use untether_core::protocol::{BehaviourKind, MocapFrame, golden};
use untether_core::time::Instant;
use untether_recording::messages::LineSeen;

use crate::controller::TickReport;
use crate::estimate::Estimation;
use crate::tick::{Control, Read, ReadState, Tick};

/// One tick of every kind of message, an operator exchange and a log line: each
/// of the channels holds one message, the state reads back as it was, and the
/// off-loop estimators wrote theirs.
#[test]
fn a_recording_holds_every_channel_and_reads_back() {
    let dir = std::env::temp_dir().join(format!("untether-record-{}", std::process::id()));
    let path = dir.join("nested").join("run.mcap");
    let off_loop = OffLoop {
        geometry: LITTLEDOG,
        fused: FusedParams::LITTLEDOG,
        names: vec!["naive", "rolling", "kinodynamic", "kinodynamic_euler"],
    };
    let mut recorder = Recorder::create(&path, "test", off_loop).unwrap();
    let Message::State(state) = golden::EXAMPLES[2].message else {
        unreachable!()
    };
    let Message::Command(command) = golden::EXAMPLES[1].message else {
        unreachable!()
    };
    let Message::Mocap(frame) = golden::EXAMPLES[3].message else {
        unreachable!()
    };
    let Message::Status(reply) = golden::EXAMPLES[8].message else {
        unreachable!()
    };
    let estimation = Estimation::new(LITTLEDOG, FusedParams::LITTLEDOG, 1);
    let mut tick = Tick::new(
        crate::controller::Controller::new(Default::default()),
        estimation,
    );
    let mut record = TickRecord::new(Instant::from_millis(10));
    record.mocap.push(Read {
        message: MocapFrame {
            body_id: 0,
            ..frame
        },
        log_ns: 5,
    });
    let read = ReadState {
        state,
        read_at: Instant::from_micros(state.robot_time),
        log_ns: 6,
    };
    tick.run(&mut record, &[read]);
    record.control = Some(Control {
        report: TickReport {
            command: Some(command),
            behaviour: BehaviourKind::Stand,
            gait: None,
            rejected: None,
            fallen: false,
            event: None,
        },
        answered: state.robot_time,
        stance: [true; 4],
        sent_log_ns: 7,
    });
    recorder.record(Entry::Tick(Box::new(record)));
    recorder.record(Entry::Operator(Box::new(Exchange {
        from: "127.0.0.1:9".parse().unwrap(),
        request: Some(golden::EXAMPLES[6].message),
        refused: None,
        reply,
    })));
    recorder.sink().record(Entry::Log {
        level: 2,
        message: "hello".into(),
        name: "t".into(),
        file: "f.rs".into(),
        line: 1,
    });
    let pose = Pose::from_wxyz([0.0, 0.0, 0.3], [1.0, 0.0, 0.0, 0.0]);
    let camera = [
        CameraEntry::Image(CompressedImage {
            timestamp: Time::from_micros(1),
            frame_id: "camera_optical".into(),
            data: vec![0xff, 0xd8],
            format: "jpeg".into(),
        }),
        CameraEntry::Calibration(CameraCalibration::pinhole(
            1,
            (640, 480),
            [550.0, 550.0, 319.5, 239.5],
            [0.0; 5],
        )),
        CameraEntry::Frame(CameraFrame {
            sequence: 1,
            arrival_us: 61_000,
            device_stamp_us: None,
            exposure_us: 1_000,
            outcome: "posed".into(),
            why: None,
            body: Some(pose),
            camera: Some(pose),
            line: Some(LineSeen {
                lines: 1,
                threshold: 181.5,
                offset_px: Some(-12.0),
                slant: Some(0.1),
                rows: Some(80),
                ground: Some([[0.3, 0.0], [0.4, 0.01]]),
                taken: Some(true),
            }),
        }),
        CameraEntry::Transform(FrameTransform {
            timestamp: Time::from_micros(1),
            parent_frame_id: "world".into(),
            child_frame_id: "camera_optical".into(),
            translation: pose.position,
            rotation: pose.orientation,
        }),
        CameraEntry::Map(
            crate::mapping::GroundMap::new(
                crate::mapping::Grid::new([0.0, 0.0], 0.02, 4, 3).unwrap(),
                crate::mapping::MapParams::default(),
            )
            .to_grid("world"),
        ),
        CameraEntry::Plan(untether_recording::foxglove::PosesInFrame {
            timestamp: Time::from_micros(1),
            frame_id: "world".into(),
            poses: vec![pose],
        }),
    ];
    for entry in camera {
        recorder.record(Entry::Camera(Box::new(entry)));
    }
    let recorded = recorder.finish().unwrap();
    assert_eq!(recorded.messages, ONBOARD.len() as u64, "{recorded:?}");
    assert_eq!(recorded.dropped, 0);

    let recording = untether_recording::Recording::open(&path).unwrap();
    let mut seen = std::collections::BTreeMap::new();
    for message in recording.messages().unwrap() {
        let message = message.unwrap();
        let channel = ONBOARD.iter().find(|c| c.topic == message.topic()).unwrap();
        assert_eq!(message.schema_name(), channel.schema_name);
        assert!(message.value().unwrap().is_object(), "{}", channel.topic);
        *seen.entry(channel.topic).or_insert(0) += 1;
        if let Some(back) = message.decode(&STATE) {
            assert_eq!(back.unwrap(), state);
            assert_eq!(message.log_time(), 6);
        }
    }
    for c in ONBOARD {
        assert_eq!(seen.get(c.topic), Some(&1), "{}", c.topic);
    }
    std::fs::remove_dir_all(dir).unwrap();
}
