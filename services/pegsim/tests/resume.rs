//! A restarted world resumes from its recording: replaying the whole frames gives exactly the
//! world the game had reached (poses, memories, bookkeeping, hash), and a torn recording resumes
//! from its last whole frame with nothing lost before it and nothing duplicated.

use pegsim::inproc::{header, play_tick, InMemoryTransport};
use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::AgentId;
use pegsim_world::recording::{read_file, Recorder};
use pegsim_world::{Frame, World};

fn played(seed: u64, ticks: usize) -> (Vec<World>, Vec<Frame>) {
    let mut world = World::new(Scenario::paper(), seed).expect("world");
    let mut bus = InMemoryTransport::default();
    let mut snapshots = vec![world.clone()];
    let mut frames = Vec::new();
    for _ in 0..ticks {
        match play_tick(&mut world, &mut bus) {
            Some(f) => frames.push(f),
            None => break,
        }
        snapshots.push(world.clone());
    }
    (snapshots, frames)
}

fn same_state(a: &World, b: &World) {
    assert_eq!(a.tick(), b.tick());
    assert_eq!(a.truth(), b.truth());
    assert_eq!(a.bookkeeping(), b.bookkeeping());
    assert_eq!(a.trajectory_hash(), b.trajectory_hash());
    for agent in AgentId::ALL {
        assert_eq!(
            a.observe(agent),
            b.observe(agent),
            "observation of {agent:?} at tick {}",
            a.tick()
        );
    }
}

#[test]
fn replaying_frames_rebuilds_the_world_at_every_cut() {
    let (snapshots, frames) = played(6, 1500);
    let n = frames.len();
    for cut in [0, 1, 2, 137, n / 2, n - 1, n] {
        let resumed = World::resume(Scenario::paper(), 6, &frames[..cut]).expect("resumes");
        same_state(&resumed, &snapshots[cut]);
    }
}

#[test]
fn a_recording_of_another_game_is_refused_naming_the_tick() {
    let (_, frames) = played(6, 50);
    let err = World::resume(Scenario::paper(), 7, &frames).expect_err("another seed");
    assert!(err.to_string().contains("tick 0"), "{err}");
}

#[test]
fn a_torn_recording_resumes_after_its_last_whole_frame() {
    let (snapshots, frames) = played(8, 400);
    let path = std::env::temp_dir().join(format!("pegsim-resume-{}.pgsm", std::process::id()));
    let _ = std::fs::remove_file(&path);
    {
        let mut rec = Recorder::create(&path, &header(&Scenario::paper(), 8)).expect("create");
        for f in &frames[..300] {
            rec.write_frame(f).expect("write");
        }
        rec.into_inner().expect("flush");
    }
    // A crash in the middle of writing frame 300: its first 17 bytes made it to disk.
    let whole = std::fs::metadata(&path).expect("meta").len();
    {
        let mut rec = Recorder::create(&path.with_extension("tmp"), &header(&Scenario::paper(), 8))
            .expect("create");
        for f in &frames[..301] {
            rec.write_frame(f).expect("write");
        }
        rec.into_inner().expect("flush");
    }
    let longer = std::fs::read(path.with_extension("tmp")).expect("read");
    std::fs::write(&path, &longer[..whole as usize + 17]).expect("torn");
    let _ = std::fs::remove_file(path.with_extension("tmp"));

    let (recording, mut recorder) = Recorder::resume(&path).expect("resume");
    assert_eq!(recording.frames.len(), 300);
    assert!(recording.torn.is_some());
    let world = World::resume(Scenario::paper(), 8, &recording.frames).expect("world");
    same_state(&world, &snapshots[300]);
    for f in &frames[300..] {
        recorder.write_frame(f).expect("append");
    }
    recorder.into_inner().expect("flush");
    let again = read_file(&path).expect("readable");
    assert!(again.torn.is_none());
    assert_eq!(again.frames, frames, "no gap, no duplicate tick");
    let _ = std::fs::remove_file(&path);
}
