//! The uds transport's socket directory keeps other users out: made with mode 0700, and one
//! that is open to others, not a directory, or a symbolic link is refused, never used.
//! (One test: it points the temporary directory of this whole test process elsewhere.)

use std::os::unix::fs::PermissionsExt;

use pegsim_transport::uds::{ensure_socket_dir, socket_dir};
use pegsim_transport::TransportError;

fn refused(what: &str) {
    match ensure_socket_dir() {
        Err(TransportError::Refused { reason, .. }) => {
            assert!(reason.contains("mode 0700"), "{what}: {reason}")
        }
        Err(e) => panic!("{what}: another error: {e}"),
        Ok(dir) => panic!("{what}: {} accepted", dir.display()),
    }
}

#[test]
fn the_socket_directory_is_the_users_alone_or_refused() {
    let tmp = std::env::temp_dir().join(format!("pegsim-sockdir-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).expect("temp dir");
    // The only test of this binary: nothing else reads the environment meanwhile.
    std::env::set_var("TMPDIR", &tmp);
    let dir = socket_dir();
    assert!(dir.starts_with(&tmp), "{}", dir.display());

    let made = ensure_socket_dir().expect("made");
    let mode = std::fs::metadata(&made).expect("dir").permissions().mode() & 0o777;
    assert_eq!(mode, 0o700);
    assert!(
        ensure_socket_dir().is_ok(),
        "an existing own 0700 directory is used"
    );

    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    refused("a directory others may enter");
    std::fs::remove_dir(&dir).expect("rmdir");

    let elsewhere = tmp.join("elsewhere");
    std::fs::create_dir(&elsewhere).expect("mkdir");
    std::fs::set_permissions(&elsewhere, std::fs::Permissions::from_mode(0o700)).expect("chmod");
    std::os::unix::fs::symlink(&elsewhere, &dir).expect("symlink");
    refused("a symbolic link");
    std::fs::remove_file(&dir).expect("rm link");

    std::fs::write(&dir, b"").expect("a file in its place");
    refused("a file");
    let _ = std::fs::remove_dir_all(&tmp);
}
