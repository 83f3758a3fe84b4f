import numpy as np, cv2, vpaccel
from vpaccel import imgproc as I
rng = np.random.default_rng(0)
img = rng.integers(0, 256, (1080, 1920), dtype=np.uint8)
a = I.resize(img, (576, 324), device="cpu"); b = I.resize(img, (576, 324), device="cuda"); r = cv2.resize(img, (576, 324), interpolation=cv2.INTER_AREA)
print("cpu!=cv", (a != r).mean(), "cuda!=cv", (b != r).mean(), "cpu!=cuda", (a != b).mean())
ys, xs = np.nonzero(a != b)
from vpaccel.imgproc import _area_table
xs_t = _area_table(1920, 576); ys_t = _area_table(1080, 324)
for y, x in list(zip(ys, xs))[:3]:
    s0, s1 = xs_t[0][x], xs_t[0][x+1]; t0, t1 = ys_t[0][y], ys_t[0][y+1]
    acc = np.float32(0)
    for j in range(t0, t1):
        row = np.float32(0)
        for k in range(s0, s1):
            row = np.float32(row + np.float32(np.float32(img[ys_t[1][j], xs_t[1][k]]) * xs_t[2][k]))
        acc = np.float32(acc + np.float32(ys_t[2][j] * row))
    print(y, x, "cpu", a[y, x], "cuda", b[y, x], "cv", r[y, x], "numpy float32 sum", repr(acc))
