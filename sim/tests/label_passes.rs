//! `docksim dataset`'s label passes, drawn only where the tires are: the same pixels as
//! the whole passes.

use controller::camera::Distortion;
use sim::frames::{FrameSource, ViewKind};
use sim::render::testbed::tire_id_of;

// The end-to-end tests' helpers (`docksim_tests`), one file for both packages.
#[allow(dead_code)]
#[path = "../../tests/src/lib.rs"]
mod support;
use support::scene;

/// The label passes drawn as `docksim dataset` draws them (both in one render pass, the
/// tires first, and only inside the tires' region) are the whole passes, drawn one after
/// the other, pixel for pixel: over random draws
/// (gear poses, a chaser raised in front, distractors), with and without a lens
/// distortion, with the gear crossing the image's edge, and multisampled.
#[test]
fn label_passes_drawn_in_the_tires_region_are_the_whole_passes() {
    let plain = scene("compound.json");
    let mut distorted = plain.clone();
    distorted.camera.distortion = Distortion {
        k1: -0.25,
        k2: 0.05,
        p1: 0.001,
        p2: -0.0015,
        k3: 0.0,
    };
    let mut cut = plain.clone();
    cut.camera.cx_px += 450.0;
    // Multisampled: the targets resolved, the region's clear reaching every sample.
    let mut msaa = plain.clone();
    msaa.render.samples = 4;
    assert!(
        FrameSource::new(&msaa, ViewKind::Camera)
            .expect("renderer")
            .renderer()
            .samples()
            > 1,
        "the adapter draws this scene multisampled"
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let opts = sim::dataset::DatasetOptions {
        frames: 6,
        seed: 23,
        out: dir.path().join("unused"),
        randomize_lighting: true,
        randomize_noise: false,
        occluded_fraction: 0.5,
        progress: Default::default(),
        workers: Default::default(),
        split: "train_pbr".into(),
        domain: sim::dataset::DomainRandomization {
            materials: true,
            backdrop: true,
            distractors: 8,
        },
    };
    let mut cropped_area = Vec::new();
    for (name, s) in [
        ("plain", &plain),
        ("distorted", &distorted),
        ("cut", &cut),
        ("msaa", &msaa),
    ] {
        for k in 0..opts.frames {
            let whole = sim::dataset::frame_label_passes(s, &opts, k, false).expect("whole");
            let part = sim::dataset::frame_label_passes(s, &opts, k, true).expect("cropped");
            let tires = whole
                .unoccluded
                .pixels()
                .filter(|p| tire_id_of(p).is_some());
            assert!(
                tires.count() > 1000,
                "{name} frame {k}: the tires are in view"
            );
            assert!(
                part.visible == whole.visible && part.unoccluded == whole.unoccluded,
                "{name} frame {k}: the passes drawn in {:?} differ from the whole ones",
                part.region
            );
            let r = part.region.expect("a region");
            cropped_area.push(r.area() as f64 / f64::from(1280 * 1024));
            // Read back cropped, as `generate` reads them without a lens distortion: the
            // whole passes' pixels in the region, and every tire pixel's id.
            let cropped = sim::dataset::frame_label_passes_cropped(s, &opts, k).expect("crop");
            assert_eq!(cropped.is_some(), name != "distorted", "{name} frame {k}");
            if let Some(([visible, unoccluded], at)) = cropped {
                assert_eq!(at, r, "{name} frame {k}: the crop's rectangle");
                for (crop, pass) in [(&visible, &whole.visible), (&unoccluded, &whole.unoccluded)] {
                    let inside =
                        image::imageops::crop_imm(pass, r.x0, r.y0, r.x1 - r.x0, r.y1 - r.y0)
                            .to_image();
                    assert!(
                        crop == &inside,
                        "{name} frame {k}: the crop differs in {r:?}"
                    );
                    assert_eq!(
                        sim::dataset::tire_ids_cropped(crop, at, 1280, 1024),
                        sim::dataset::tire_ids(pass),
                        "{name} frame {k}: tire ids of the crop"
                    );
                }
            }
        }
    }
    // The region is a part of the frame, not all of it.
    assert!(
        cropped_area.iter().all(|&a| a < 0.6),
        "regions' shares of the frame: {cropped_area:?}"
    );
}
