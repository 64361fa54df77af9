//! Contract: a run that goes non-finite or overlaps deeper than the model represents stops with
//! a typed error naming the step and the particle(s), instead of continuing with garbage.

use spherojam_core::Model;
use spherojam_core::{MIN_MU, SimError, Simulation};
use spherojam_core::{Mixture, sheared_mixture};
use spherojam_core::{Real, Vec3};

fn sim() -> Simulation {
    let (sys, state) =
        sheared_mixture(&Mixture::new(64, 0.6, 1.3), Model::default(), 1e-3, 3).unwrap();
    spherojam_tests::serial_simulation(sys, state).unwrap()
}

#[test]
fn non_finite_state_names_step_and_particle() {
    let mut s = sim();
    for _ in 0..5 {
        s.step().unwrap();
    }
    // Poison one velocity: the first particle found non-finite is named.
    s.state.vel[0] = Vec3::new(Real::NAN, 0.0, 0.0);
    match s.step() {
        Err(SimError::NonFinite { particle, step, .. }) => {
            assert_eq!(step, 6);
            assert_eq!(particle, 0);
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
}

/// The check runs chunk by chunk inside the integrator's last loop (in parallel on rayon, from
/// 512 particles): the particle named is still the first non-finite one of the state, the one
/// the serial backend names.
#[test]
fn chunked_check_names_the_first_non_finite_particle() {
    let (sys, state) =
        sheared_mixture(&Mixture::new(1024, 0.6, 1.3), Model::default(), 1e-3, 3).unwrap();
    let named = |parallel: bool| {
        let mut s = spherojam_tests::serial_simulation(sys.clone(), state.clone()).unwrap();
        if parallel {
            s.set_backend(spherojam_backends::BackendKind::Rayon.make(2));
        }
        s.step().unwrap();
        // In two different chunks of the split (128 particles each on 2 threads).
        s.state.omega[900] = Vec3::new(0.0, Real::INFINITY, 0.0);
        s.state.omega[700] = Vec3::new(0.0, 0.0, Real::NAN);
        match s.step() {
            Err(SimError::NonFinite { particle, step, .. }) => {
                assert_eq!(step, 2);
                let finite = |i: usize| {
                    let st = &s.state;
                    st.pos[i]
                        .iter()
                        .chain(st.vel[i].iter())
                        .chain(st.omega[i].iter())
                        .all(|x| x.is_finite())
                };
                assert!(!finite(particle) && (0..particle).all(finite), "particle {particle}");
                particle
            }
            other => panic!("expected NonFinite, got {other:?}"),
        }
    };
    assert_eq!(named(true), named(false));
}

#[test]
fn coincident_centres_stop_the_run() {
    let mut s = sim();
    s.step().unwrap();
    let p = s.state.pos[5];
    s.state.pos[9] = p + Vec3::new(1e-5, 0.0, 0.0);
    // The forces of the stepped state are cached; an edit of the state must drop them.
    s.invalidate_forces();
    match s.step() {
        Err(SimError::DeepOverlap { i, j, mu, step }) => {
            assert_eq!((i.min(j), i.max(j)), (5, 9));
            assert!(mu < MIN_MU, "mu {mu}");
            assert_eq!(step, 1);
            let msg = SimError::DeepOverlap { i, j, mu, step }.to_string();
            assert!(msg.contains("particles 5 and 9") && msg.contains("step 1"), "{msg}");
        }
        other => panic!("expected DeepOverlap, got {other:?}"),
    }
}
