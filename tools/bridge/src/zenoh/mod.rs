//! The Zenoh bridge between hosts (`regrasp-zenoh`): chosen services cross from local iceoryx2
//! shared memory to Zenoh key expressions `<key_prefix>/<service>` and back, as the message
//! bytes behind a small versioned header ([`wire`]), keeping each service's queue policy
//! ([`forward`]), configured in the pipeline file ([`settings`]).

pub mod forward;
pub mod settings;
pub mod wire;

pub use forward::run;
pub use settings::Settings;
