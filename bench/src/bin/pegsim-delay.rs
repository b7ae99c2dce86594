//! `pegsim-delay`: a TCP relay that delays each direction by `--delay-ms` (a user-space netem
//! delay for `scripts/zenoh-netem.sh` on kernels without `sch_netem`); see
//! [`pegsim_bench::delay`].

fn main() -> std::process::ExitCode {
    pegsim_bench::delay::main()
}
