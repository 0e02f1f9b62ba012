"""OpenCV's equivalent of `frame_to_pose` (the reference figure of the vision bench):
grey, 3x3 closing, Otsu binarization, external contours, area filter, moment centroids,
the front pair's midpoint and P3P (cv2.solveP3P) on the four tires of a 1280x1024 frame,
on one thread. Run: `python3 frame_to_pose_opencv.py FRAME.png` with opencv-python-headless
and numpy installed; prints the median wall time over 200 runs."""
import statistics
import sys
import time

import cv2
import numpy as np

cv2.setNumThreads(1)
img = cv2.imread(sys.argv[1], cv2.IMREAD_COLOR)
assert img is not None and img.shape[:2] == (1024, 1280), "a 1280x1024 frame"
K = np.array([[1250.0, 0, 640.0], [0, 1250.0, 512.0], [0, 0, 1]])
model = np.array([[-140.83, 0, 0], [99.17, 100, 0], [99.17, -100, 0]], dtype=np.float64)
kernel = np.ones((3, 3), np.uint8)


def locate(frame):
    grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    closed = cv2.morphologyEx(grey, cv2.MORPH_CLOSE, kernel)
    _, binary = cv2.threshold(closed, 0, 255, cv2.THRESH_BINARY_INV + cv2.THRESH_OTSU)
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    blobs = []
    for c in contours:
        m = cv2.moments(c)
        if m["m00"] < 300 or m["m00"] > 200000:
            continue
        blobs.append((m["m00"], m["m10"] / m["m00"], m["m01"] / m["m00"]))
    blobs.sort(reverse=True)
    if len(blobs) < 4:
        return None
    # The two largest are the front pair (nearer), the others B and C.
    (_, x1, y1), (_, x2, y2), (_, xb, yb), (_, xc, yc) = blobs[:4]
    pts = np.array([[(x1 + x2) / 2, (y1 + y2) / 2], [xb, yb], [xc, yc]], dtype=np.float64)
    n, rvecs, tvecs = cv2.solveP3P(model, pts, K, None, flags=cv2.SOLVEPNP_P3P)
    return n


assert locate(img), "the gear is found"
times = []
for _ in range(200):
    t0 = time.perf_counter()
    locate(img)
    times.append(time.perf_counter() - t0)
print(f"OpenCV {cv2.__version__}: median {1e3 * statistics.median(times):.3f} ms over 200 runs")
