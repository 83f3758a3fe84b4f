"""The Warp-free core of vpaccel: result types, geometry of lines and accumulators, checks
and the host finishing steps, shared by the Warp wrappers (``vpaccel.hough``,
``vpaccel.segments``, ``vpaccel.imgproc``) and the OpenCV/numpy twins
(``vpaccel.reference``), which import this and never Warp."""
