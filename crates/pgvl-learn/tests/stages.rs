//! Every training stage on tiny grid data: losses fall, freezing is real, checkpoints round-trip,
//! bad inputs are clear errors.

use std::path::{Path, PathBuf};

use pgvl_data::{
    DatasetConfig, EpisodeSplitConfig, Expert, GreedyGridExpert, ImageSplitConfig, SplitsConfig, generate_all,
};
use pgvl_learn::*;
use pgvl_world::{GridConfig, GridWorld};

fn dataset(dir: &Path, world: GridConfig) -> PathBuf {
    generate(dir, world, &GreedyGridExpert, [600, 120, 1500, 10])
}

/// The grid's datasets with `sizes` = plan, demo and test episodes and autoencoder images.
fn generate(dir: &Path, world: GridConfig, expert: &impl Expert<GridWorld>, sizes: [usize; 4]) -> PathBuf {
    let [plan, demo, auto, test] = sizes;
    let cfg = DatasetConfig {
        seed: 5,
        stay_steps: 0,
        splits: SplitsConfig {
            plan: EpisodeSplitConfig { episodes: plan, images: false },
            demo: EpisodeSplitConfig { episodes: demo, images: true },
            auto: ImageSplitConfig { images: auto },
            test: EpisodeSplitConfig { episodes: test, images: true },
        },
    };
    let meta = serde_json::to_string(&world).unwrap();
    let w = GridWorld::new(world).unwrap();
    std::fs::create_dir_all(dir).unwrap();
    generate_all(&w, expert, &meta, &cfg, dir, &()).unwrap();
    dir.to_path_buf()
}

fn records(dir: &Path) -> Vec<EpochRecord> {
    std::fs::read_to_string(dir.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn fit(epochs: usize, batch: usize, lr: f64) -> FitConfig {
    FitConfig {
        epochs,
        batch_size: batch,
        lr,
        val_fraction: 0.2,
        patience: 0,
        seed: 1,
        ..FitConfig::default()
    }
}

fn tiny_encoder() -> EncoderConfig {
    EncoderConfig { channels: vec![4, 8], latent: 16 }
}

fn assert_falls(dir: &Path, factor: f64) {
    let r = records(dir);
    let (first, last) = (r.first().unwrap(), r.last().unwrap());
    assert!(
        last.train_loss < factor * first.train_loss,
        "{}: loss {} → {} did not fall below {factor} × its first epoch",
        dir.display(),
        first.train_loss,
        last.train_loss
    );
}

fn weights(dir: &Path, file: &str) -> Weights {
    Weights::read(&dir.join(file)).unwrap()
}

/// The shared fixture: data, π_mp and the autoencoder, trained once.
struct Fixture {
    _tmp: tempfile::TempDir,
    root: PathBuf,
    data: PathBuf,
    policy: Checkpoint,
    autoencoder: Checkpoint,
}

fn fixture() -> Fixture {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().to_path_buf();
    let data = dataset(&root.join("data"), GridConfig::default());
    let plan = EpisodeSet::load(&data.join("plan.safetensors"), false).unwrap();
    let pcfg = PolicyTrainConfig {
        policy: PolicyConfig { hidden: vec![64, 64], head: Head::Classification, ..PolicyConfig::default() },
        fit: fit(8, 64, 3e-3),
    };
    let policy = train_policy(&plan, &pcfg, StageDir::new(&root.join("policy"))).unwrap();
    let auto = ImageSet::load(&data.join("auto.safetensors")).unwrap();
    let acfg = AutoencoderTrainConfig { encoder: tiny_encoder(), fit: fit(10, 32, 3e-3) };
    let autoencoder = train_autoencoder(&auto, &acfg, StageDir::new(&root.join("ae"))).unwrap();
    Fixture { _tmp: tmp, root, data, policy, autoencoder }
}

fn visuomotor_cfg() -> VisuomotorTrainConfig {
    VisuomotorTrainConfig {
        latent_hidden: vec![32],
        latent: fit(3, 64, 3e-3),
        e2e: fit(1, 64, 1e-3),
        demo_episodes: 0,
    }
}

#[test]
fn all_stages_train_freeze_and_round_trip() {
    let f = fixture();

    // Eq. 1: π_mp learns the greedy planner.
    assert_falls(&f.policy.dir, 0.5);
    let last = records(&f.policy.dir).last().unwrap().clone();
    assert!(last.val_accuracy.unwrap() > 0.8, "π_mp accuracy {:?}", last.val_accuracy);
    let meta = pgvl_data::SafetensorsFile::open(&f.policy.dir.join("weights.safetensors")).unwrap();
    let names: Vec<&str> = meta.tensors().iter().map(|t| t.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "layers.0.bias",
            "layers.0.weight",
            "layers.1.bias",
            "layers.1.weight",
            "layers.2.bias",
            "layers.2.weight"
        ]
    );
    assert_eq!(meta.info("layers.0.weight").unwrap().shape, vec![64, 4], "PyTorch layout [out, in]");

    // Eq. 2: the autoencoder's reconstruction error falls.
    assert_falls(&f.autoencoder.dir, 0.7);

    // Eq. 4, Latent/y: only f_latent changes.
    let demo = EpisodeSet::load(&f.data.join("demo.safetensors"), true).unwrap();
    let latent = train_visuomotor(
        &demo,
        &f.policy,
        &f.autoencoder,
        Variant::LatentY,
        &visuomotor_cfg(),
        StageDir::new(&f.root.join("latent")),
    )
    .unwrap();
    let (ae_w, pi_w) =
        (weights(&f.autoencoder.dir, "weights.safetensors"), weights(&f.policy.dir, "weights.safetensors"));
    let first_latent = weights(&latent.dir, "weights.safetensors");
    for name in ae_w.names().into_iter().filter(|n| n.starts_with("encoder.")) {
        assert_eq!(
            first_latent.get(name).unwrap(),
            ae_w.get(name).unwrap(),
            "{name} changed in a Latent run"
        );
    }
    for name in pi_w.names() {
        let v = latent.weights.get(&format!("policy.{name}")).unwrap();
        assert_eq!(v, pi_w.get(name).unwrap(), "policy.{name} changed in a Latent run");
    }
    let initial_latent = records(&latent.dir);
    assert!(initial_latent.last().unwrap().train_loss < initial_latent[0].train_loss);

    // Eq. 4, E2E/xy: everything trains.
    let e2e = train_visuomotor(
        &demo,
        &f.policy,
        &f.autoencoder,
        Variant::E2eXy,
        &visuomotor_cfg(),
        StageDir::new(&f.root.join("e2e")),
    )
    .unwrap();
    let encoder_changed = ae_w
        .names()
        .into_iter()
        .filter(|n| n.starts_with("encoder."))
        .any(|n| e2e.weights.get(n).unwrap() != ae_w.get(n).unwrap());
    assert!(encoder_changed, "E2E must train the encoder");
    let policy_changed = pi_w
        .names()
        .into_iter()
        .any(|n| e2e.weights.get(&format!("policy.{n}")).unwrap() != pi_w.get(n).unwrap());
    assert!(policy_changed, "E2E must train π_mp");
    assert_eq!(e2e.config.variant.as_deref(), Some("e2e/xy"));

    // Finetune/y: both phases recorded, latent first.
    let ft = train_visuomotor(
        &demo,
        &f.policy,
        &f.autoencoder,
        Variant::FinetuneY,
        &visuomotor_cfg(),
        StageDir::new(&f.root.join("ft")),
    )
    .unwrap();
    let stages: Vec<String> = records(&ft.dir).iter().map(|r| r.stage.clone()).collect();
    assert_eq!(stages, ["finetune/latent", "finetune/latent", "finetune/latent", "finetune/e2e"]);
    let ft_encoder_changed = ae_w
        .names()
        .into_iter()
        .filter(|n| n.starts_with("encoder."))
        .any(|n| ft.weights.get(n).unwrap() != ae_w.get(n).unwrap());
    assert!(ft_encoder_changed, "Finetune's E2E phase must train the encoder it froze in its Latent phase");

    // Baselines.
    let bcfg = BaselineTrainConfig {
        encoder: tiny_encoder(),
        hidden: vec![32],
        head: Head::Classification,
        fit: fit(8, 32, 3e-3),
        demo_episodes: 0,
        ..BaselineTrainConfig::default()
    };
    let bc = train_image_bc(&demo, &bcfg, StageDir::new(&f.root.join("bc"))).unwrap();
    assert_falls(&bc.dir, 0.8);
    let env = train_env_decoder(&demo, &f.policy, &bcfg, StageDir::new(&f.root.join("env"))).unwrap();
    assert_falls(&env.dir, 0.8);
    assert!(
        env.weights.names().iter().any(|n| n.starts_with("policy."))
            && env.weights.names().iter().any(|n| n.starts_with("env_decoder."))
    );

    // Bad inputs: a checkpoint of the wrong kind, a dataset of another image size, another architecture.
    let e = train_visuomotor(
        &demo,
        &f.autoencoder,
        &f.autoencoder,
        Variant::E2eY,
        &visuomotor_cfg(),
        StageDir::new(&f.root.join("bad1")),
    )
    .unwrap_err();
    assert!(e.is_bad_input() && e.to_string().contains("expected `policy`"), "{e}");
    let small = dataset(&f.root.join("small"), GridConfig { size: 16, ..GridConfig::default() });
    let demo16 = EpisodeSet::load(&small.join("demo.safetensors"), true).unwrap();
    let e = train_visuomotor(
        &demo16,
        &f.policy,
        &f.autoencoder,
        Variant::E2eY,
        &visuomotor_cfg(),
        StageDir::new(&f.root.join("bad2")),
    )
    .unwrap_err();
    assert!(e.is_bad_input() && e.to_string().contains("16×16"), "{e}");
    let mut other = f.policy.clone();
    other.config.architecture = Architecture::Policy {
        policy: PolicyConfig { hidden: vec![8], head: Head::Classification, ..PolicyConfig::default() },
    };
    let e = train_visuomotor(
        &demo,
        &other,
        &f.autoencoder,
        Variant::E2eY,
        &visuomotor_cfg(),
        StageDir::new(&f.root.join("bad3")),
    )
    .unwrap_err();
    assert!(matches!(e, LearnError::ShapeMismatch { .. }), "{e}");
    let plan = EpisodeSet::load(&f.data.join("plan.safetensors"), false).unwrap();
    let e = train_image_bc(&plan, &bcfg, StageDir::new(&f.root.join("bad4"))).unwrap_err();
    assert!(e.to_string().contains("image"), "{e}");
}

#[test]
fn same_seed_same_weights_and_nan_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let data = dataset(&tmp.path().join("data"), GridConfig::default());
    let plan = EpisodeSet::load(&data.join("plan.safetensors"), false).unwrap();
    let cfg = PolicyTrainConfig {
        policy: PolicyConfig { hidden: vec![16], head: Head::Regression, ..PolicyConfig::default() },
        fit: fit(2, 64, 1e-3),
    };
    let a = train_policy(&plan, &cfg, StageDir::new(&tmp.path().join("a"))).unwrap();
    let b = train_policy(&plan, &cfg, StageDir::new(&tmp.path().join("b"))).unwrap();
    let bytes = |c: &Checkpoint| std::fs::read(c.dir.join("weights.safetensors")).unwrap();
    assert_eq!(bytes(&a), bytes(&b), "same config and seed ⇒ same weights");

    let mut bad = cfg.clone();
    bad.fit.lr = 1e30;
    bad.fit.epochs = 5;
    let e = train_policy(&plan, &bad, StageDir::new(&tmp.path().join("nan"))).unwrap_err();
    assert!(matches!(e, LearnError::NonFiniteLoss { .. }), "{e}");
}

#[test]
fn resume_continues_where_a_run_stopped() {
    let tmp = tempfile::tempdir().unwrap();
    let data = dataset(&tmp.path().join("data"), GridConfig::default());
    let plan = EpisodeSet::load(&data.join("plan.safetensors"), false).unwrap();
    // A constant rate, so that a 2-epoch run is the first half of a 4-epoch one (a cosine
    // schedule spans the configured epochs; it is a function of the step, restored on resume).
    let cfg = |epochs| PolicyTrainConfig {
        policy: PolicyConfig { hidden: vec![16], head: Head::Classification, ..PolicyConfig::default() },
        fit: FitConfig { schedule: Schedule::Constant, ..fit(epochs, 64, 1e-3) },
    };
    let straight = train_policy(&plan, &cfg(4), StageDir::new(&tmp.path().join("straight"))).unwrap();
    let dir = tmp.path().join("resumed");
    train_policy(&plan, &cfg(2), StageDir::new(&dir)).unwrap();
    // As if a 4-epoch run had been interrupted after its second epoch (resuming checks that
    // the config is the one the run started with).
    let state = dir.join("state-policy.json");
    let mut s: serde_json::Value = serde_json::from_slice(&std::fs::read(&state).unwrap()).unwrap();
    s["finished"] = false.into();
    std::fs::write(&state, serde_json::to_vec(&s).unwrap()).unwrap();
    let config = dir.join("config.json");
    let mut c: serde_json::Value = serde_json::from_slice(&std::fs::read(&config).unwrap()).unwrap();
    c["train"]["fit"]["epochs"] = 4.into();
    std::fs::write(&config, serde_json::to_vec(&c).unwrap()).unwrap();
    let e = train_policy(&plan, &cfg(3), StageDir::new(&dir).resume(true)).unwrap_err();
    assert!(matches!(&e, LearnError::ResumeMismatch { key, .. } if key == "train.fit.epochs"), "{e}");
    let resumed = train_policy(&plan, &cfg(4), StageDir::new(&dir).resume(true)).unwrap();
    assert_eq!(records(&resumed.dir).iter().map(|r| r.epoch).collect::<Vec<_>>(), [1, 2, 3, 4]);
    let bytes = |c: &Checkpoint, f: &str| std::fs::read(c.dir.join(f)).unwrap();
    assert_eq!(
        bytes(&straight, "last-policy.safetensors"),
        bytes(&resumed, "last-policy.safetensors"),
        "a resumed run ends with the same weights as an uninterrupted one"
    );
}

#[test]
fn algorithm_1_runs_end_to_end() {
    let tmp = tempfile::tempdir().unwrap();
    let data = dataset(&tmp.path().join("data"), GridConfig::default());
    let plan = EpisodeSet::load(&data.join("plan.safetensors"), false).unwrap();
    let demo = EpisodeSet::load(&data.join("demo.safetensors"), true).unwrap();
    let auto = ImageSet::load(&data.join("auto.safetensors")).unwrap();
    let pcfg = PolicyTrainConfig {
        policy: PolicyConfig { hidden: vec![32], head: Head::Classification, ..PolicyConfig::default() },
        fit: fit(2, 64, 3e-3),
    };
    let acfg = AutoencoderTrainConfig { encoder: tiny_encoder(), fit: fit(1, 64, 3e-3) };
    let out = tmp.path().join("alg1");
    let cfg = Algorithm1Config {
        policy: pcfg,
        autoencoder: acfg,
        visuomotor: visuomotor_cfg(),
        variant: Variant::FinetuneXy,
    };
    let pi_img = pgvl_algorithm_1(&plan, &demo, &auto, &cfg, &out, &()).unwrap();
    assert_eq!(pi_img.config.kind(), CheckpointKind::Visuomotor);
    assert_eq!(pi_img.config.variant.as_deref(), Some("finetune/xy"));
    for stage in ["policy", "autoencoder", "visuomotor"] {
        assert!(out.join(stage).join("weights.safetensors").exists(), "{stage}");
    }
}

#[test]
fn the_multimodal_heads_train_every_policy_stage_and_act() {
    let f = fixture();
    let plan = EpisodeSet::load(&f.data.join("plan.safetensors"), false).unwrap();
    let demo = EpisodeSet::load(&f.data.join("demo.safetensors"), true).unwrap();
    let test = EpisodeSet::load(&f.data.join("test.safetensors"), true).unwrap();
    let rows = test.steps().min(64);
    let (x, y) = (&test.x[..rows * test.dx], &test.y[..rows * test.dy]);
    let (h, w) = test.image_hw;
    let images = &test.image.as_deref().unwrap()[..rows * h * w];
    let falls = |dir: &Path| {
        let r = records(dir);
        let (first, last) = (r.first().unwrap().train_loss, r.last().unwrap().train_loss);
        assert!(last < first, "{}: loss {first} → {last} did not fall", dir.display());
    };
    for head in [Head::Joint, Head::Mixture] {
        let name = format!("{head:?}");
        let policy = PolicyConfig { hidden: vec![32], head, modes: 3, obstacles: SetConfig::default() };
        let pcfg = PolicyTrainConfig { policy, fit: fit(4, 64, 3e-3) };
        let pi = train_policy(&plan, &pcfg, StageDir::new(&f.root.join(format!("pi-{name}")))).unwrap();
        falls(&pi.dir);
        let u = MpPolicy::load(&pi).unwrap().act(x, y);
        assert_eq!(u.len(), rows * test.du, "{name}");
        if head == Head::Joint {
            assert!(u.iter().all(|v| [-1.0, 0.0, 1.0].contains(v)), "{name}: moves {u:?}");
        }
        // π_img starts from this π_mp and trains through its head (Eq. 4).
        let e2e = train_visuomotor(
            &demo,
            &pi,
            &f.autoencoder,
            Variant::E2eY,
            &visuomotor_cfg(),
            StageDir::new(&f.root.join(format!("e2e-{name}"))),
        )
        .unwrap();
        let bcfg = BaselineTrainConfig {
            encoder: tiny_encoder(),
            hidden: vec![32],
            head,
            modes: 3,
            fit: fit(3, 32, 3e-3),
            demo_episodes: 0,
        };
        let bc = train_image_bc(&demo, &bcfg, StageDir::new(&f.root.join(format!("bc-{name}")))).unwrap();
        falls(&bc.dir);
        for ckpt in [&e2e, &bc] {
            let u = ImagePolicyRunner::load(ckpt).unwrap().act(x, images);
            assert_eq!(u.len(), rows * test.du, "{name}: {}", ckpt.dir.display());
            assert!(u.iter().all(|v| v.is_finite()), "{name}: {u:?}");
        }
    }
}

#[test]
fn the_obstacle_set_encoder_trains_acts_and_refuses_worlds_without_slots() {
    let tmp = tempfile::tempdir().unwrap();
    let world = GridConfig {
        obstacles: pgvl_world::GridObstacleConfig { count: [1, 3], ..Default::default() },
        ..GridConfig::default()
    };
    let expert = pgvl_data::GridAStarExpert { planner: Default::default() };
    let data = generate(&tmp.path().join("data"), world, &expert, [200, 40, 300, 5]);
    let plan = EpisodeSet::load(&data.join("plan.safetensors"), false).unwrap();
    let set = PolicyConfig {
        hidden: vec![32],
        head: Head::Classification,
        obstacles: SetConfig { hidden: vec![16, 16], context: true },
        ..PolicyConfig::default()
    };
    let pcfg = PolicyTrainConfig { policy: set.clone(), fit: fit(4, 64, 3e-3) };
    let pi = train_policy(&plan, &pcfg, StageDir::new(&tmp.path().join("pi"))).unwrap();
    assert_falls(&pi.dir, 1.0);
    assert_eq!(pi.config.dims.slots, SlotLayout { goal_dim: 2, slot_width: 5 });
    // Every slot shares one normalisation, so an obstacle reads the same in any slot.
    let y = &pi.normalization.y;
    for k in 0..5 {
        for s in 1..3 {
            assert_eq!(y.mean[2 + k], y.mean[2 + 5 * s + k]);
            assert_eq!(y.std[2 + k], y.std[2 + 5 * s + k]);
        }
    }
    // The checkpoint loads into the set network again and acts in {-1, 0, 1}.
    let test = EpisodeSet::load(&data.join("test.safetensors"), true).unwrap();
    let rows = test.steps().min(32);
    let u = MpPolicy::load(&pi).unwrap().act(&test.x[..rows * test.dx], &test.y[..rows * test.dy]);
    assert_eq!(u.len(), rows * test.du);
    assert!(u.iter().all(|v| [-1.0, 0.0, 1.0].contains(v)), "{u:?}");
    // π_img carries the set encoder inside (its latent map predicts y, slots and all).
    let demo = EpisodeSet::load(&data.join("demo.safetensors"), true).unwrap();
    let auto = ImageSet::load(&data.join("auto.safetensors")).unwrap();
    let acfg = AutoencoderTrainConfig { encoder: tiny_encoder(), fit: fit(2, 32, 3e-3) };
    let ae = train_autoencoder(&auto, &acfg, StageDir::new(&tmp.path().join("ae"))).unwrap();
    let e2e = train_visuomotor(
        &demo,
        &pi,
        &ae,
        Variant::E2eY,
        &visuomotor_cfg(),
        StageDir::new(&tmp.path().join("e2e")),
    )
    .unwrap();
    let (h, w) = test.image_hw;
    let images = &test.image.as_deref().unwrap()[..rows * h * w];
    let u = ImagePolicyRunner::load(&e2e).unwrap().act(&test.x[..rows * test.dx], images);
    assert_eq!(u.len(), rows * test.du);
    // A world without slots is refused, naming the key, before anything is written.
    let open = dataset(&tmp.path().join("open"), GridConfig::default());
    let open_plan = EpisodeSet::load(&open.join("plan.safetensors"), false).unwrap();
    let out = tmp.path().join("refused");
    let err = train_policy(&open_plan, &pcfg, StageDir::new(&out)).unwrap_err();
    assert!(err.to_string().contains("policy.obstacles"), "{err}");
    assert!(!out.exists(), "a refused stage wrote {}", out.display());
    let zero = PolicyTrainConfig {
        policy: PolicyConfig { obstacles: SetConfig { hidden: vec![16, 0], context: true }, ..set },
        ..pcfg
    };
    let err = train_policy(&plan, &zero, StageDir::new(&out)).unwrap_err();
    assert!(err.to_string().contains("policy.obstacles.hidden"), "{err}");
    assert!(!out.exists(), "a refused stage wrote {}", out.display());
}
