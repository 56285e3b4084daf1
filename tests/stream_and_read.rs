//! The crate's facade for the Python package, without Python: `FrameStream` hands out, in
//! order, the frames `generate` writes (labels byte for byte, the PNG's pixels, mask, NOCS,
//! depth and targets as the files decode), `Dataset` reads the same frames back, and a stream
//! limited or closed early ends its thread.

mod common;
use arsynth::commands::generate::stream::{FrameStream, Next};
use arsynth::dataset::{Config, Dataset, Frame};
use arsynth::Shard;
use common::*;
use std::path::Path;
use std::time::Duration;

const SMALL: &str = r#"
    [sequences]
    per_scene = 2
    frames = 3
    [output]
    rgb_format = "png"
    targets = "mobilepose"
    "#;

fn npy(path: &Path) -> Vec<f32> {
    npyz::NpyFile::new(std::io::BufReader::new(std::fs::File::open(path).unwrap())).unwrap().into_vec::<f32>().unwrap()
}

/// Every frame a stream hands out, until it ends.
fn drain(stream: &FrameStream) -> Vec<Frame> {
    let mut frames = Vec::new();
    loop {
        match stream.next_within(Duration::from_millis(100)).unwrap() {
            Next::Frame(f) => frames.push(*f),
            Next::Waiting => {}
            Next::End => return frames,
        }
    }
}

/// The frame's files, read here: labels bytes, the PNG's pixels, the mask, NOCS and depth
/// through the facade's decoders, the targets with npyz.
fn assert_is_the_files(frame: &Frame, out: &Path) {
    let dir = out.join(&frame.sequence);
    let stem = format!("{:06}", frame.index);
    let at = |suffix: &str| dir.join(format!("{stem}{suffix}"));
    assert_eq!(frame.labels, std::fs::read(at(".labels.json")).unwrap(), "{stem} labels");
    let rgb = image::open(at(".rgb.png")).unwrap().to_rgb8();
    assert_eq!((frame.width, frame.height), rgb.dimensions());
    assert!(frame.rgb == rgb.into_raw(), "{stem} rgb");
    assert!(frame.mask == arsynth::dataset::read_mask(&at(".mask.png")).unwrap().2, "{stem} mask");
    let nocs: Vec<f32> = arsynth::dataset::read_nocs(&at(".nocs.exr")).unwrap().2.into_iter().flatten().collect();
    assert!(frame.nocs == nocs, "{stem} nocs");
    assert!(frame.depth == arsynth::dataset::read_depth(&at(".depth.exr")).unwrap().2, "{stem} depth");
    let targets = frame.targets.as_ref().expect("targets written");
    assert!(targets.heatmap == npy(&at(".heatmap.npy")) && targets.offsets == npy(&at(".offsets.npy")), "{stem} targets");
    assert!(targets.shape == npy(&at(".shape.npy")), "{stem} shape target");
}

#[test]
fn a_stream_hands_out_the_frames_generate_writes_and_open_reads_them_back() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    generate(dir.path(), &config_text(SMALL), &out, &[]);
    let config = Config::load(&dir.path().join("config.toml")).unwrap();
    let stream = FrameStream::start(config, Shard::WHOLE, None).unwrap();
    assert_eq!(stream.len(), 6);
    let frames = drain(&stream);
    let order: Vec<(String, usize)> = frames.iter().map(|f| (f.sequence.clone(), f.index)).collect();
    let want: Vec<(String, usize)> =
        ["seq000", "seq001"].iter().flat_map(|s| (0..3).map(move |i| (format!("procedural-floor/{s}"), i))).collect();
    assert_eq!(order, want, "every frame once, in order");
    for frame in &frames {
        assert_is_the_files(frame, &out);
    }
    let dataset = Dataset::open(&out).unwrap();
    assert_eq!(dataset.len(), 6);
    assert_eq!(dataset.read_many(&[0, 1, 2, 3, 4, 5]).unwrap(), frames, "open reads back what stream handed out");
    let err = format!("{:#}", Dataset::open(dir.path()).err().expect("not a dataset"));
    assert!(err.contains("no arsynth dataset"), "{err}");
}

#[test]
fn a_stream_limited_or_closed_early_ends_its_thread() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("config.toml");
    write(&cfg, &config_text("[sequences]\nper_scene = 3\nframes = 8\n"));
    let config = Config::load(&cfg).unwrap();
    let limited = FrameStream::start(config.clone(), Shard::WHOLE, Some(5)).unwrap();
    assert_eq!((limited.len(), drain(&limited).len()), (5, 5));
    // Shard 1 of 2 owns unit 1 only; closed after its first frame, the stream ends at once.
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut stream = FrameStream::start(config, Shard::new(1, 2).unwrap(), None).unwrap();
        let first = loop {
            if let Next::Frame(f) = stream.next_within(Duration::from_millis(100)).unwrap() {
                break f;
            }
        };
        stream.close();
        let _ = done_tx.send((stream.len(), first.sequence.clone(), matches!(stream.next_within(Duration::ZERO), Ok(Next::End))));
    });
    let (len, sequence, ended) = done_rx.recv_timeout(Duration::from_secs(120)).expect("close() returned");
    assert_eq!((len, sequence.as_str(), ended), (8, "procedural-floor/seq001", true));
}
