"""2D keypoints from the video itself: BlazePose on each person's crop, mapped to COCO-17.

* :mod:`.blazepose`: the detector (MediaPipe's BlazePose, models inside the wheel, no network);
* :mod:`.coco_map`: its 33 landmarks → COCO-17 as ViTPose places them (calibrated);
* :mod:`.extract`: a whole video, every person, cached beside the video;
* :mod:`.keypoints`: boxes from an HMR input, the keypoints file, cues for one sequence.
"""
