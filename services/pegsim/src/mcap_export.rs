//! A recording as an MCAP file that Foxglove (or Lichtblick) opens as it is: the topics of
//! [`crate::scene`], JSON messages with their `jsonschema` schemas embedded, one message per
//! topic and tick where the topic has one, log times = game time (tick × dt).
//!
//! Written with the `mcap` crate without compression (no C code; chunks with CRCs, message
//! indexes and a summary, so readers can seek). A 20 s game is about 3 MB: `/tf` and
//! `/game/state` make most of it (see docs/foxglove.md for the measured sizes).

use pegsim_geometry::LoadScenario;
use std::collections::BTreeMap;
use std::io::{Seek, Write};

use pegsim_interfaces::scenario::{Scenario, ScenarioError};
use pegsim_world::recording::Recording;
use pegsim_world::Frame;

use crate::scene::{Message, SceneInfo, SceneStream, TickState, Topic};

/// Why an MCAP file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum McapExportError {
    /// The recording's header holds a scenario that does not parse or validate.
    #[error("the recording's header holds an invalid scenario: {0}")]
    InvalidScenario(#[source] ScenarioError),
    /// The MCAP writer (or the file under it) failed.
    #[error("writing MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
}

/// The profile field of the MCAP header: no ROS; Foxglove reads JSON + jsonschema as it is.
const PROFILE: &str = "";

/// The state of one recorded frame.
pub fn tick_state(frame: &Frame) -> TickState {
    TickState {
        tick: frame.tick,
        poses: frame.poses,
        phase: frame.phase,
        roles: frame.roles,
        outcome: frame.outcome,
        commanded: Some(frame.commanded),
        pursuit_distances: None,
    }
}

/// Writes scene messages into an MCAP file: one schema per message type, one channel per topic.
pub struct McapSink<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channels: Vec<u16>,
    sequence: u32,
}

impl<W: Write + Seek> McapSink<W> {
    /// Start a file on `out`, declaring every topic of [`Topic::ALL`]; `metadata` goes into an
    /// MCAP metadata record named `pegsim`.
    pub fn new(out: W, metadata: &BTreeMap<String, String>) -> Result<Self, McapExportError> {
        let options = mcap::WriteOptions::new()
            .compression(None)
            .profile(PROFILE)
            .library(concat!("pegsim ", env!("CARGO_PKG_VERSION")));
        let mut writer = options.create(out)?;
        let mut schema_ids: BTreeMap<&str, u16> = BTreeMap::new();
        let mut channels = Vec::with_capacity(Topic::ALL.len());
        for topic in Topic::ALL {
            let schema = topic.schema();
            let id = match schema_ids.get(schema.name) {
                Some(&id) => id,
                None => {
                    let id =
                        writer.add_schema(schema.name, schema.encoding, schema.text.as_bytes())?;
                    schema_ids.insert(schema.name, id);
                    id
                }
            };
            channels.push(writer.add_channel(id, &topic.name(), "json", &BTreeMap::new())?);
        }
        writer.write_metadata(&mcap::records::Metadata {
            name: "pegsim".into(),
            metadata: metadata.clone(),
        })?;
        Ok(McapSink {
            writer,
            channels,
            sequence: 0,
        })
    }

    /// Write `messages` (in log-time order).
    pub fn write(&mut self, messages: &[Message]) -> Result<(), McapExportError> {
        for m in messages {
            self.sequence = self.sequence.wrapping_add(1);
            let header = mcap::records::MessageHeader {
                channel_id: self.channels[m.topic.index()],
                sequence: self.sequence,
                log_time: m.log_time_ns,
                publish_time: m.log_time_ns,
            };
            self.writer.write_to_known_channel(&header, &m.data)?;
        }
        Ok(())
    }

    /// Write the summary and hand back the writer's output.
    pub fn finish(mut self) -> Result<W, McapExportError> {
        self.writer.finish()?;
        Ok(self.writer.into_inner())
    }
}

/// Write `recording` as MCAP to `out`.
pub fn export_mcap<W: Write + Seek>(recording: &Recording, out: W) -> Result<W, McapExportError> {
    let scenario = Scenario::from_toml(&recording.header.scenario_toml)
        .map_err(McapExportError::InvalidScenario)?;
    let metadata = BTreeMap::from([
        ("scenario".to_string(), scenario.name.clone()),
        ("seed".to_string(), recording.header.seed.to_string()),
        ("build".to_string(), recording.header.build.clone()),
        (
            "scenario_toml".to_string(),
            recording.header.scenario_toml.clone(),
        ),
    ]);
    let mut sink = McapSink::new(out, &metadata)?;
    let mut stream = SceneStream::new(SceneInfo::of(&scenario));
    let mut messages = Vec::new();
    for frame in &recording.frames {
        messages.clear();
        stream.tick(&tick_state(frame), &mut messages);
        sink.write(&messages)?;
    }
    sink.finish()
}

/// `pegsim export FILE --format mcap [--out PATH]`: write to `out`, or to standard output (MCAP
/// needs to seek back, so the file is built in memory first).
pub fn export_to(recording: &Recording, out: Option<&std::path::Path>) -> anyhow::Result<()> {
    use anyhow::Context as _;
    match out {
        Some(path) => {
            let file = std::fs::File::create(path)
                .with_context(|| format!("creating {}", path.display()))?;
            let mut file = export_mcap(recording, std::io::BufWriter::new(file))?;
            file.flush()
                .with_context(|| format!("writing {}", path.display()))?;
        }
        None => {
            let bytes = export_mcap(recording, std::io::Cursor::new(Vec::new()))?.into_inner();
            match std::io::stdout().lock().write_all(&bytes) {
                Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
                other => other.context("writing to standard output")?,
            }
        }
    }
    Ok(())
}

/// `--record FILE.mcap`: whether `path` asks for MCAP (by its extension, any case).
pub fn is_mcap_path(path: &std::path::Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// Where a run recording to `FILE.mcap` keeps its native recording while the game plays (the
/// world writes, and a restarted world resumes from, the native format): `.FILE.mcap.pgsm`
/// beside it. [`convert_native`] turns it into the MCAP file afterwards.
pub fn native_path_for(mcap_path: &std::path::Path) -> std::path::PathBuf {
    let name = mcap_path
        .file_name()
        .map_or_else(|| "recording".into(), |n| n.to_string_lossy().into_owned());
    mcap_path.with_file_name(format!(".{name}.pgsm"))
}

/// Write the native recording `native` as MCAP to `mcap_path`, then remove `native`. On any
/// failure the native recording is left where it is (nothing is lost) and the error names it.
pub fn convert_native(native: &std::path::Path, mcap_path: &std::path::Path) -> anyhow::Result<()> {
    use anyhow::Context as _;
    let recording = pegsim_world::recording::read_file(native)
        .with_context(|| format!("reading the game's recording {}", native.display()))?;
    export_to(&recording, Some(mcap_path)).with_context(|| {
        format!(
            "writing {} (the native recording stays in {})",
            mcap_path.display(),
            native.display()
        )
    })?;
    std::fs::remove_file(native).with_context(|| format!("removing {}", native.display()))
}
