//! Recording a run as MCAP, written on a thread of its own: the control
//! thread only copies fixed-size records into a lock-free queue (no
//! allocation, no lock); the recorder thread turns them into JSON messages
//! with JSON Schemas, so Foxglove, Lichtblick and Rerun open the file.
//!
//! Topics: `/state` (each state entered, with the properties of the
//! transition that entered it), `/sensor/<channel>` (every sample the
//! control thread read), `/command/<actuator>` (the arbitrated, safety-
//! filtered command), and, when the platform's driver provides the display
//! channels `arm.link_poses` / `sim.object_poses`, the 3D scene for
//! Foxglove's 3D panel: `/tf` (`foxglove.FrameTransform`) and
//! `/scene/obstacles`, `/scene/objects`, `/scene/arm`
//! (`foxglove.SceneUpdate`; see `scene.rs`). Log times are simulated time, so
//! a lockstep recording is the same every run. The action (XML) and the
//! manifest are attached.
//! The file is written beside its target and renamed when complete: a run
//! that ends never leaves a half-written recording behind.

use std::{
    collections::BTreeMap,
    fs::File,
    io::BufWriter,
    path::{Path, PathBuf},
    sync::Arc,
    thread::JoinHandle,
};

use crossbeam_queue::ArrayQueue;
use serde_json::json;

use crate::live::LiveSink;

mod scene;
pub(crate) use scene::{LINK_POSES, OBJECT_POSES, Scene};

/// Most values one recorded sample holds (longer channels are cut, and the
/// cut is said in the recording's metadata).
pub const MAX_VALUES: usize = 192;

/// One fixed-size record from the control thread.
// Fixed size on purpose: records are copied into a queue allocated at
// start-up; boxing the large variant would allocate on the tick.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy)]
pub(crate) enum Record {
    /// A state was entered through `via` (state index, transition index).
    State { state: u16, via: Option<(u16, u16)>, time_s: f64 },
    /// A sensor sample.
    Sample { channel: u16, time_s: f64, len: u16, values: [f64; MAX_VALUES] },
    /// An arbitrated actuator command.
    Command { actuator: u16, time_s: f64, command: eima_plugin_api::Command },
}

/// The names the recorder needs to turn records into messages.
pub(crate) struct Names {
    pub states: Vec<String>,
    /// Per state, per transition: the properties.
    pub vias: Vec<Vec<Vec<String>>>,
    pub channels: Vec<(String, String)>,
    pub actuators: Vec<String>,
    /// The 3D scene, when the run has a world to show.
    pub scene: Option<Scene>,
    /// The run's start on its clock, s (0 but under `eima serve`, whose
    /// clock goes on across actions): the time of the messages written
    /// before any tick (the obstacles).
    pub start_s: f64,
}

/// A recording being written.
pub(crate) struct Recorder {
    pub queue: Arc<ArrayQueue<Record>>,
    end: RecorderEnd,
    pub dropped: u64,
}

/// The thread that writes a recording, or, once it is joined, its result.
enum WriterThread {
    Running(JoinHandle<Result<(), String>>),
    Joined(Result<(), String>),
}

/// What closes a recording, from whichever thread ends the run first (the
/// control loop, or the watchdog when the control loop is stuck).
#[derive(Clone)]
pub(crate) struct RecorderEnd {
    thread: Arc<std::sync::Mutex<Option<WriterThread>>>,
    done: Arc<std::sync::atomic::AtomicBool>,
    /// Set by the recorder thread as it ends.
    exited: Arc<std::sync::atomic::AtomicBool>,
}

impl RecorderEnd {
    /// Writes what is queued, closes the file and renames it into place;
    /// `Ok` also if another thread already did.
    pub fn finish(&self) -> Result<(), String> {
        self.done.store(true, std::sync::atomic::Ordering::Release);
        // The lock is held across the join: a second caller waits for the
        // first, and gets its result, so neither returns before the file is
        // in place.
        let mut thread = self.thread.lock().map_err(|_| "the recorder's handle was poisoned".to_owned())?;
        if let Some(WriterThread::Running(_)) = &*thread
            && let Some(WriterThread::Running(h)) = thread.take()
        {
            let result = h.join().unwrap_or_else(|_| Err("the recorder thread panicked".to_owned()));
            *thread = Some(WriterThread::Joined(result));
        }
        match &*thread {
            Some(WriterThread::Joined(r)) => r.clone(),
            _ => Ok(()),
        }
    }

    fn running(&self) -> bool {
        !self.exited.load(std::sync::atomic::Ordering::Acquire)
    }
}

const STATE_SCHEMA: &str = r#"{"type":"object","title":"eima state entry","properties":{"state":{"type":"string"},"time_s":{"type":"number"},"via":{"type":"array","items":{"type":"string"}}},"required":["state","time_s"]}"#;
/// A command: its kind and that kind's fields (a twist's `linear` and
/// `angular`; a gripper's `width`, `speed`, `force`; a multi-finger hand's
/// `spread`, `angles`, `speed`, `forces`).
const COMMAND_SCHEMA: &str = r##"{"type":"object","title":"eima command","properties":{"time_s":{"type":"number"},"kind":{"enum":["twist","gripper","fingers"]},"linear":{"$ref":"#/$defs/v3"},"angular":{"$ref":"#/$defs/v3"},"width":{"type":"number"},"speed":{"type":"number"},"force":{"type":"number"},"spread":{"type":"number"},"angles":{"$ref":"#/$defs/v3"},"forces":{"$ref":"#/$defs/v3"}},"required":["time_s","kind"],"additionalProperties":false,"$defs":{"v3":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3}}}"##;
const VALUES_SCHEMA: &str = r#"{"type":"object","title":"eima values","properties":{"time_s":{"type":"number"},"values":{"type":"array","items":{"type":"number"}}},"required":["time_s","values"]}"#;

/// A temporary name beside `path` (same folder, so a rename is atomic):
/// outputs are written there and renamed into place when complete, so a
/// run or command that ends early never leaves a half-written file.
pub fn temp_beside(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .join(format!(".{name}.{}.part", std::process::id()))
}

/// Writes `bytes` to `path` whole: into [`temp_beside`], then renamed into
/// place (a disk that fills part-way leaves neither file behind).
pub fn write_whole(path: &Path, bytes: &[u8]) -> Result<(), String> {
    let tmp = temp_beside(path);
    let fail = |e: std::io::Error| {
        let _ = std::fs::remove_file(&tmp);
        format!("{}: cannot write: {e}", path.display())
    };
    std::fs::write(&tmp, bytes).map_err(fail)?;
    std::fs::rename(&tmp, path).map_err(fail)
}

impl Recorder {
    /// Starts recording into `path` (created at the end, whole), and/or
    /// streaming the same messages to `live` sinks (a live view).
    pub fn start(
        path: Option<&Path>,
        names: Names,
        attachments: Vec<(String, String, Vec<u8>)>,
        live: Vec<Arc<dyn LiveSink>>,
    ) -> Result<Recorder, String> {
        let file = match path {
            Some(path) => {
                let part = temp_beside(path);
                let file =
                    File::create(&part).map_err(|e| format!("{}: cannot write the recording: {e}", path.display()))?;
                Some((file, part, path.to_path_buf()))
            }
            None => None,
        };
        let queue = Arc::new(ArrayQueue::new(4096));
        let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let exited = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (q, d, x) = (queue.clone(), done.clone(), exited.clone());
        let thread = std::thread::Builder::new()
            .name("eima-recorder".to_owned())
            .spawn(move || {
                let (file, paths) = match file {
                    Some((f, part, target)) => (Some(f), Some((part, target))),
                    None => (None, None),
                };
                let result = match (write(file, &q, &d, &names, &attachments, &live), paths) {
                    (Ok(()), Some((part, target))) => {
                        std::fs::rename(&part, &target).map_err(|e| format!("{}: {e}", target.display()))
                    }
                    (Err(e), Some((part, _))) => {
                        let _ = std::fs::remove_file(&part);
                        Err(e)
                    }
                    (result, None) => result,
                };
                x.store(true, std::sync::atomic::Ordering::Release);
                result
            })
            .map_err(|e| format!("cannot start the recorder thread: {e}"))?;
        let end =
            RecorderEnd { thread: Arc::new(std::sync::Mutex::new(Some(WriterThread::Running(thread)))), done, exited };
        Ok(Recorder { queue, end, dropped: 0 })
    }

    /// Hands a record to the recorder. `wait`: when the queue is full, wait
    /// for room (lockstep, no deadline) rather than drop it (realtime).
    #[inline]
    pub fn push(&mut self, record: Record, wait: bool) {
        let mut r = record;
        loop {
            match self.queue.push(r) {
                Ok(()) => return,
                // Wait for room, unless the recorder thread has stopped (a
                // write error): then nothing will ever make room.
                Err(back) if wait && self.end.running() => {
                    r = back;
                    std::thread::yield_now();
                }
                Err(_) => {
                    self.dropped += 1;
                    return;
                }
            }
        }
    }

    /// Writes what is queued, closes the file and renames it into place.
    pub fn finish(self) -> Result<(), String> {
        self.end.finish()
    }

    /// What closes the recording from another thread.
    pub fn end(&self) -> RecorderEnd {
        self.end.clone()
    }
}

/// A command's message (see [`COMMAND_SCHEMA`]).
fn command_json(time_s: f64, command: &eima_plugin_api::Command) -> serde_json::Value {
    use eima_plugin_api::Command;
    let mut m = json!({"time_s": time_s, "kind": command.kind()});
    match command {
        Command::Twist(t) => {
            m["linear"] = json!(t.linear);
            m["angular"] = json!(t.angular);
        }
        Command::Gripper(g) => {
            m["width"] = json!(g.width);
            m["speed"] = json!(g.speed);
            m["force"] = json!(g.force);
        }
        Command::Fingers(f) => {
            m["spread"] = json!(f.spread);
            m["angles"] = json!(f.angles);
            m["speed"] = json!(f.speed);
            m["forces"] = json!(f.forces);
        }
        Command::None => {}
    }
    m
}

/// Where the recorder's messages go: the MCAP file, if one is written, and
/// every live sink; each topic's channel in each.
struct Out<'a> {
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    live: &'a [Arc<dyn LiveSink>],
    /// Per topic: its MCAP channel, and its channel in each live sink.
    topics: Vec<(u16, Vec<u32>)>,
    sequence: u32,
}

fn mcap_error(e: mcap::McapError) -> String {
    format!("writing the recording: {e}")
}

impl Out<'_> {
    /// Adds a schema to the file: its id (0 without a file), name and text,
    /// as [`topic`](Self::topic) takes them.
    fn schema<'s>(&mut self, name: &'s str, schema: &'s str) -> Result<(u16, &'s str, &'s str), String> {
        let id = match &mut self.mcap {
            Some(w) => w.add_schema(name, "jsonschema", schema.as_bytes()).map_err(mcap_error)?,
            None => 0,
        };
        Ok((id, name, schema))
    }

    /// Adds topic `topic` of schema `(id, name, text)`: its index.
    fn topic(
        &mut self,
        (id, name, schema): (u16, &str, &str),
        topic: &str,
        meta: &BTreeMap<String, String>,
    ) -> Result<usize, String> {
        let channel = match &mut self.mcap {
            Some(w) => w.add_channel(id, topic, "json", meta).map_err(mcap_error)?,
            None => 0,
        };
        let live = self.live.iter().map(|l| l.advertise(topic, name, schema)).collect();
        self.topics.push((channel, live));
        Ok(self.topics.len() - 1)
    }

    /// One message of topic `topic` at `time_s`.
    fn message(&mut self, topic: usize, time_s: f64, body: &serde_json::Value) -> Result<(), String> {
        let ns = (time_s * 1e9).round() as u64;
        let bytes = body.to_string();
        let (channel, live) = &self.topics[topic];
        if let Some(w) = &mut self.mcap {
            self.sequence = self.sequence.wrapping_add(1);
            let header = mcap::records::MessageHeader {
                channel_id: *channel,
                sequence: self.sequence,
                log_time: ns,
                publish_time: ns,
            };
            w.write_to_known_channel(&header, bytes.as_bytes()).map_err(mcap_error)?;
        }
        for (sink, id) in self.live.iter().zip(live) {
            sink.publish(*id, ns, bytes.as_bytes());
        }
        Ok(())
    }
}

fn write(
    file: Option<File>,
    queue: &ArrayQueue<Record>,
    done: &std::sync::atomic::AtomicBool,
    names: &Names,
    attachments: &[(String, String, Vec<u8>)],
    live: &[Arc<dyn LiveSink>],
) -> Result<(), String> {
    // zstd chunks, compressed on this thread alone: the same bytes every
    // run, whatever the machine's core count.
    let mcap = match file {
        Some(file) => Some(
            mcap::WriteOptions::new()
                .compression(Some(mcap::Compression::Zstd))
                .compression_threads(0)
                .profile("")
                .create(BufWriter::new(file))
                .map_err(mcap_error)?,
        ),
        None => None,
    };
    let mut w = Out { mcap, live, topics: Vec::new(), sequence: 0 };
    let none = BTreeMap::new();
    let state_schema = w.schema("eima.StateEntry", STATE_SCHEMA)?;
    let values_schema = w.schema("eima.Values", VALUES_SCHEMA)?;
    let state_channel = w.topic(state_schema, "/state", &none)?;
    let mut sensor_channels = Vec::new();
    for (name, unit) in &names.channels {
        let meta =
            BTreeMap::from([("unit".to_owned(), unit.clone()), ("max_values".to_owned(), MAX_VALUES.to_string())]);
        sensor_channels.push(w.topic(values_schema, &format!("/sensor/{name}"), &meta)?);
    }
    let command_schema = w.schema("eima.Command", COMMAND_SCHEMA)?;
    let mut command_channels = Vec::new();
    for a in &names.actuators {
        command_channels.push(w.topic(command_schema, &format!("/command/{a}"), &none)?);
    }
    let scene_channels = match &names.scene {
        Some(scene) => {
            let (tf_text, update_text) = (scene::frame_transform_schema(), scene::scene_update_schema());
            let tf = w.schema("foxglove.FrameTransform", &tf_text)?;
            let update = w.schema("foxglove.SceneUpdate", &update_text)?;
            let tf = w.topic(tf, "/tf", &none)?;
            let obstacles = w.topic(update, "/scene/obstacles", &none)?;
            let objects = w.topic(update, "/scene/objects", &none)?;
            let arm = w.topic(update, "/scene/arm", &none)?;
            Some((scene, tf, [obstacles, objects, arm]))
        }
        None => None,
    };
    if let Some(mcap) = &mut w.mcap {
        for (name, media_type, data) in attachments {
            mcap.attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: name.clone(),
                media_type: media_type.clone(),
                data: data.as_slice().into(),
            })
            .map_err(mcap_error)?;
        }
    }
    if let Some((scene, _, [update, ..])) = scene_channels
        && let Some(obstacles) = scene::obstacles(scene)
    {
        w.message(update, names.start_s, &obstacles)?;
    }
    loop {
        let Some(record) = queue.pop() else {
            if done.load(std::sync::atomic::Ordering::Acquire) && queue.is_empty() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_micros(200));
            continue;
        };
        if let (Record::Sample { channel, time_s, len, values }, Some((scene, tf, [_, objects, arm]))) =
            (&record, scene_channels)
        {
            let values = &values[..*len as usize];
            if scene.links == Some(*channel as usize) {
                let (transforms, links) = scene::links(*time_s, values);
                for t in &transforms {
                    w.message(tf, *time_s, t)?;
                }
                w.message(arm, *time_s, &links)?;
            } else if scene.objects == Some(*channel as usize) {
                w.message(objects, *time_s, &scene::objects(scene, *time_s, values))?;
            }
        }
        let (channel, time_s, body) = match record {
            Record::State { state, via, time_s } => {
                let mut m = json!({"state": names.states[state as usize], "time_s": time_s});
                if let Some((s, t)) = via {
                    m["via"] = json!(names.vias[s as usize][t as usize]);
                }
                (state_channel, time_s, m)
            }
            Record::Sample { channel, time_s, len, values } => {
                // A display channel's values end at its NaN padding (the
                // objects past the last); every other sample is finite (the
                // executor refuses non-finite ones). JSON has no NaN.
                let values = &values[..len as usize];
                let end = values.iter().position(|v| !v.is_finite()).unwrap_or(values.len());
                (sensor_channels[channel as usize], time_s, json!({"time_s": time_s, "values": &values[..end]}))
            }
            Record::Command { actuator, time_s, command } => {
                (command_channels[actuator as usize], time_s, command_json(time_s, &command))
            }
        };
        w.message(channel, time_s, &body)?;
    }
    if let Some(mut mcap) = w.mcap {
        mcap.finish().map_err(mcap_error)?;
    }
    Ok(())
}
