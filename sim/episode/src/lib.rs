//! docksim's episode: one closed-loop docking episode (paper III-A2, IV, V): the target flown along its
//! motion by its platform, camera frames rendered every T_s, the controller's vision,
//! prediction, planning and speed control turning them into chaser commands, and the
//! world's contact events scoring the attempt.

pub mod frames;
pub mod record;
pub mod run;

pub use record::{
    EpisodeRecord, EpisodeSettings, FrameRecord, Metrics, Outcome, PredictionCheck, Sample,
};
pub use run::{
    ChaserKinematics, EpisodeError, EpisodeOptions, run_episode, run_episode_controlled,
    run_episode_with,
};
