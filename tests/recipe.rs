//! Demonstrations rebuilt from a recipe: a short regeneration reproduces its recorded checksum,
//! `zoo train` rebuilds missing ones and says so, and a wrong checksum is refused.

mod common;

use common::zoo;

fn fixture() -> String {
    std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/hopper-demos-3.recipe.toml"),
    )
    .unwrap()
}

#[test]
fn a_recipe_rebuilds_its_demonstrations_bit_for_bit() {
    let dir = common::fresh_dir("recipe", "rebuild");
    std::fs::create_dir_all(&dir).unwrap();
    let recipe = dir.join("h.recipe.toml");
    std::fs::write(&recipe, fixture()).unwrap();
    let demos = dir.join("h.safetensors");
    let (code, stdout, stderr) = zoo(&["demos", "--recipe", recipe.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("4044e7332d5bbab55f3ce67b7cbb6f0f2464c5187875309e8972120fc4600361 as recorded"),
        "{stdout}"
    );
    let loaded = zoo::imitation::Demonstrations::load(&demos).unwrap();
    assert_eq!((loaded.episode_lengths.len(), loaded.len()), (3, 3000));
    assert_eq!(
        zoo::imitation::recipe::content_sha256(&loaded),
        "4044e7332d5bbab55f3ce67b7cbb6f0f2464c5187875309e8972120fc4600361"
    );

    // Missing, they are rebuilt by the trainer that needs them.
    std::fs::remove_file(&demos).unwrap();
    let run = dir.join("run");
    let args = ["train", "--algo", "gail", "--iters", "1", "--batch", "200", "--demos", demos.to_str().unwrap()];
    let (code, _, stderr) = zoo(&[&args[..], &["--out", run.to_str().unwrap()]].concat());
    assert_eq!(code, 0, "{stderr}");
    assert!(stderr.contains("is missing; rebuilding it from"), "{stderr}");
    assert_eq!(zoo::imitation::Demonstrations::load(&demos).unwrap(), loaded);
}

#[test]
fn a_rebuild_whose_checksum_differs_is_refused_and_writes_nothing() {
    let dir = common::fresh_dir("recipe", "wrong");
    std::fs::create_dir_all(&dir).unwrap();
    let recipe = dir.join("h.recipe.toml");
    std::fs::write(&recipe, fixture().replace("4044e733", "00000000")).unwrap();
    let (code, _, stderr) = zoo(&["demos", "--recipe", recipe.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(stderr.contains("rebuilt demonstrations have sha256 4044e733"), "{stderr}");
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1, "only the recipe is left");
}

/// Files recorded before zoo kept per-step rewards recover them by replay: replaying sampled,
/// complete-only demonstrations (whose seeds skip the episodes that fell) gives exactly the
/// rewards, final observations and ends the recording kept, and a trajectory the env does not
/// reproduce, or one that starts from no nearby seed, is refused.
#[test]
fn replay_recovers_what_the_recording_kept_and_refuses_what_it_cannot_reproduce() {
    let expert = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("checkpoints/experts/hopper.safetensors");
    let (task, actor, _) = zoo::model::load_policy(&expert).unwrap();
    let recorded = zoo::imitation::Demonstrations::record(task, &actor, 3, 5, true, true).unwrap();
    assert!(recorded.transitions.is_some() && recorded.episode_terminated.is_some());
    let old_style = zoo::imitation::Demonstrations { transitions: None, episode_terminated: None, ..recorded.clone() };

    let mut replayed = old_style.clone();
    replayed.replay(5).unwrap();
    assert_eq!(replayed, recorded);

    let mut tampered = old_style.clone();
    let i = 1500 * tampered.obs_dim + 2;
    tampered.obs[i] += 1e-12;
    let err = tampered.replay(5).unwrap_err();
    assert!(zoo::error_text(&err).contains("trajectory 1 diverges from its replay at step 500"), "{err:#}");

    let mut unseeded = old_style;
    let err = unseeded.replay(1_000_000).unwrap_err();
    assert!(
        zoo::error_text(&err).contains("trajectory 0 of these Hopper-v5 demonstrations starts from no reset seed"),
        "{err:#}"
    );
}
