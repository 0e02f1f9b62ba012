use image::RgbaImage;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::coco::coco_rle_every_pixel;
use super::{coco_rle, coco_rle_within, tire_ids, tire_ids_cropped, tire_ids_in};
use crate::render::testbed::tire_id_of;
use controller::vision::PixelRect;

#[test]
fn tire_ids_are_tire_id_of_every_pixel() {
    // Every red level with green, blue and alpha at values around the label colours.
    let levels = [0u8, 1, 49, 50, 100, 150, 200, 250, 255];
    let mut px = Vec::new();
    for r in 0..=255u8 {
        for &g in &levels {
            for &b in &levels {
                for a in [0u8, 128, 255] {
                    px.extend_from_slice(&[r, g, b, a]);
                }
            }
        }
    }
    let n = (px.len() / 4) as u32;
    let img = RgbaImage::from_raw(n, 1, px).expect("image");
    let expected: Vec<Option<u8>> = img
        .pixels()
        .map(|p| tire_id_of(p).map(|k| k as u8))
        .collect();
    assert_eq!(tire_ids(&img), expected);
}

#[test]
fn rle_within_the_box_equals_the_rle_of_every_pixel() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (w, h) = (37u32, 23u32);
    let n = (w * h) as usize;
    let mut masks: Vec<Vec<bool>> = vec![vec![false; n], vec![true; n]];
    // Boxes at the corners and edges, full-height and full-width bands, single pixels,
    // random blobs.
    for (x0, y0, x1, y1) in [
        (0, 0, 0, 0),
        (36, 22, 36, 22),
        (0, 0, 36, 0),
        (5, 0, 9, 22),
        (0, 4, 36, 6),
        (30, 10, 36, 22),
        (3, 3, 20, 15),
    ] {
        masks.push(
            (0..n)
                .map(|i| {
                    let (x, y) = (i % w as usize, i / w as usize);
                    (x0..=x1).contains(&x) && (y0..=y1).contains(&y)
                })
                .collect(),
        );
    }
    for p in [0.02, 0.3, 0.9] {
        for _ in 0..20 {
            masks.push((0..n).map(|_| rng.random_range(0.0..1.0) < p).collect());
        }
    }
    for m in &masks {
        let every = coco_rle_every_pixel(|i| m[i], w, h);
        assert_eq!(coco_rle(|i| m[i], w, h), every);
        // Given any rectangle holding every set pixel: the box, and the box grown.
        let set: Vec<(u32, u32)> = (0..n)
            .filter(|&i| m[i])
            .map(|i| ((i % w as usize) as u32, (i / w as usize) as u32))
            .collect();
        if let (Some(x0), Some(x1), Some(y0), Some(y1)) = (
            set.iter().map(|p| p.0).min(),
            set.iter().map(|p| p.0).max(),
            set.iter().map(|p| p.1).min(),
            set.iter().map(|p| p.1).max(),
        ) {
            for g in [0, 1, 5, 40] {
                let r = PixelRect {
                    x0: x0.saturating_sub(g),
                    y0: y0.saturating_sub(g),
                    x1: x1 + 1 + g,
                    y1: y1 + 1 + g,
                };
                assert_eq!(coco_rle_within(|i| m[i], w, h, Some(r)), every, "{r:?}");
            }
        }
    }
}

/// Tire ids read inside a rectangle holding every tire pixel are the ids of the whole
/// image; outside it, nothing is read.
#[test]
fn tire_ids_in_a_region_holding_the_tires_are_the_whole_image_ids() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (w, h) = (64u32, 48u32);
    let colour = |k: usize| {
        let c = crate::render::testbed::tire_id_colour(k);
        image::Rgba([(c[0] * 255.0).round() as u8, 0, 0, 255])
    };
    for _ in 0..30 {
        let r = PixelRect {
            x0: rng.random_range(0..w),
            y0: rng.random_range(0..h),
            x1: 0,
            y1: 0,
        };
        let r = PixelRect {
            x1: rng.random_range(r.x0 + 1..=w),
            y1: rng.random_range(r.y0 + 1..=h),
            ..r
        };
        // Every fifth a region of whole rows (a crop as wide as the image).
        let r = if rng.random_range(0..5) == 0 {
            PixelRect { x0: 0, x1: w, ..r }
        } else {
            r
        };
        let mut img = RgbaImage::from_pixel(w, h, image::Rgba([0, 0, 0, 255]));
        let mut outside = img.clone();
        for (x, y, p) in img.enumerate_pixels_mut() {
            let t = rng.random_range(0..6usize);
            if r.contains(x as usize, y as usize) && t < 4 {
                *p = colour(t);
            } else if t < 4 {
                outside.put_pixel(x, y, colour(t));
            }
        }
        assert_eq!(tire_ids_in(&img, Some(r)), tire_ids(&img));
        // Given the region's pixels alone (a crop, as the label passes are read back).
        let crop = image::imageops::crop_imm(&img, r.x0, r.y0, r.x1 - r.x0, r.y1 - r.y0);
        assert_eq!(tire_ids_cropped(&crop.to_image(), r, w, h), tire_ids(&img));
        assert!(tire_ids(&img).iter().any(Option::is_some));
        // Tires outside the region are not read.
        assert!(tire_ids_in(&outside, Some(r)).iter().all(Option::is_none));
    }
}
