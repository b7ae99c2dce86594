//! A reader takes samples only from its service's own writer (`Writers`), over real iceoryx2
//! shared memory in one process: the role's node's samples are handed on, another node's are
//! counted and dropped, in the order they were sent.

use iceoryx2::prelude::*;
use pegsim_interfaces::{names, AgentId, WheelCommand};
use pegsim_transport::{publisher, subscriber, Domain, Writers};

#[test]
fn only_the_roles_own_node_is_read_and_the_others_are_counted() {
    let run = format!("writers-unit-{}", std::process::id());
    // The test's own domain: no other test's nodes, and none of its own left for them.
    let domain = Domain::scratch("writers");
    let service = names::command(&run, AgentId::Evader);
    // A forger creates the service first, with room for one more writer than the role has.
    let forger = NodeBuilder::new()
        .name(&NodeName::new("forger").expect("name"))
        .config(domain.config())
        .create::<ipc::Service>()
        .expect("forger node");
    let forged = forger
        .service_builder(&ServiceName::new(&service).expect("service name"))
        .publish_subscribe::<WheelCommand>()
        .max_publishers(2)
        .max_subscribers(1)
        .max_nodes(16)
        .history_size(0)
        .subscriber_max_buffer_size(8)
        .enable_safe_overflow(true)
        .create()
        .expect("the forger's service")
        .publisher_builder()
        .create()
        .expect("the forger's publisher");
    let world = domain.open_node(&run, "world").expect("world node");
    let evader = domain.open_node(&run, "evader").expect("evader node");
    let rx = subscriber::<WheelCommand>(&world, &service).expect("the world's subscriber");
    let tx = publisher::<WheelCommand>(&evader, &service).expect("the evader's publisher");
    let mut writers = Writers::role(&service, &run, "evader").in_domain(&domain);

    for tick in 0..3 {
        forged
            .send_copy(WheelCommand {
                tick: 100 + tick,
                ..WheelCommand::default()
            })
            .expect("forged");
        tx.send(WheelCommand {
            tick,
            ..WheelCommand::default()
        })
        .expect("own");
    }
    let mut taken = Vec::new();
    let n = rx
        .drain_from(&mut writers, |c| taken.push(c.tick))
        .expect("drain");
    assert_eq!(n, 3);
    assert_eq!(taken, vec![0, 1, 2], "only the evader's, in order");
    assert_eq!(writers.foreign(), 3, "the forger's counted");

    // A second process for the evader's role is refused while the first lives.
    match domain.open_node(&run, "evader") {
        Err(pegsim_transport::TransportError::Duplicate { pid, .. }) => {
            assert_eq!(pid, std::process::id())
        }
        Err(e) => panic!("another error: {e}"),
        Ok(_) => panic!("a second evader node was opened"),
    }
}
