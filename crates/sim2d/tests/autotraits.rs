//! The public types can cross threads: many environments run in parallel.

use sim2d::{Env, EnvParams, Error, Lidar, Picture, Step, StepOutcome, World};

fn send_sync<T: Send + Sync>() {}

#[test]
fn public_types_are_send_and_sync() {
    send_sync::<Env>();
    send_sync::<World>();
    send_sync::<EnvParams>();
    send_sync::<Lidar>();
    send_sync::<Step>();
    send_sync::<StepOutcome>();
    send_sync::<Error>();
    send_sync::<Picture<'static>>();
}
